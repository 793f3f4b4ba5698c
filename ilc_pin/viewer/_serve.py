"""The meshcat server process started by `server.MeshcatServer` (not meant to be run by hand).

    python -m ilc_pin.viewer._serve --port 7000 --parent-pid PID

It differs from `meshcat-server` in two ways. Its web server listens on 127.0.0.1 only
(meshcat 0.3.2 listens on every interface). And it watches its parent: when the parent
process is gone (even killed with SIGKILL, which runs no cleanup) the server exits within
WATCH_PERIOD_S. Polling `os.getppid()` works on Linux and macOS and, unlike
PR_SET_PDEATHSIG, does not fire when merely the thread that started the server ends.

Protocol on stdout: `port=N`, `zmq_url=...`, `web_url=...` once listening, or one line
`error=...` before exiting with code 1.
"""

from __future__ import annotations

import argparse
import os
import socket
import sys

HOST = "127.0.0.1"
PORT_ATTEMPTS = 100
WATCH_PERIOD_S = 0.2


def free_port(start: int, attempts: int = PORT_ATTEMPTS, exclude: int = -1) -> int:
    """The first port >= start (not `exclude`) that can be bound on HOST; OSError if none."""
    for port in range(start, min(start + attempts, 65536)):
        if port == exclude:
            continue
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as tornado does
            try:
                s.bind((HOST, port))
            except OSError:
                continue
        return port
    raise OSError(f"no free port on {HOST} in {start}..{start + attempts - 1}")


def serve(port: int, zmq_port: int, parent_pid: int) -> None:
    import tornado.ioloop
    from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LocalBridge(ZMQWebSocketBridge):  # type: ignore[misc]
        def make_app(self):  # type: ignore[no-untyped-def]
            app = super().make_app()
            listen = app.listen
            app.listen = lambda p, **kw: listen(p, address=HOST, **kw)
            return app

    bridge = LocalBridge(zmq_url=f"tcp://{HOST}:{zmq_port}", host=HOST, port=port)

    def watch_parent() -> None:
        if os.getppid() != parent_pid:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(watch_parent, WATCH_PERIOD_S * 1000).start()
    print(f"port={port}\nzmq_url={bridge.zmq_url}\nweb_url={bridge.web_url}", flush=True)
    devnull = open(os.devnull, "w")  # nobody reads our pipes after start-up
    sys.stdout = sys.stderr = devnull
    os.dup2(devnull.fileno(), 1)
    os.dup2(devnull.fileno(), 2)
    bridge.run()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--port", type=int, default=7000)
    parser.add_argument("--zmq-port", type=int, default=6000)
    parser.add_argument("--parent-pid", type=int, required=True)
    args = parser.parse_args(argv)
    if os.getppid() != args.parent_pid:  # the parent died before we got here
        return 1
    try:
        port = free_port(args.port)
        zmq_port = free_port(args.zmq_port, exclude=port)
        serve(port, zmq_port, args.parent_pid)
    except Exception as exc:  # report any start-up failure through the protocol
        print(f"error={type(exc).__name__}: {exc}", flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
