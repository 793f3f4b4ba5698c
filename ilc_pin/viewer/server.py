"""A live meshcat server for replays: started on 127.0.0.1, stopped by its pid, never left
behind (see `_serve.py` for how it notices that its parent died)."""

from __future__ import annotations

import logging
import os
import select
import signal
import subprocess
import sys
import time
from typing import Any

from ilc_pin.errors import IlcError

log = logging.getLogger(__name__)

START_TIMEOUT_S = 20.0


class ViewerError(IlcError):
    """The meshcat server could not be started or reached."""


class MeshcatServer:
    """A meshcat server subprocess. Use as a context manager, or `start()` / `stop()`.

    port: the first web port to try; a busy one moves to the next free port (logged, and
    `port` / `requested_port` tell which). `pid` is the server process id.
    """

    def __init__(self, port: int = 7000) -> None:
        if not 1 <= port <= 65535:
            raise ViewerError(f"web port {port} is not a TCP port; give one in 1..65535 "
                              "(default 7000; a busy one moves to the next free port)")
        self.requested_port = port
        self.port = port
        self.zmq_url = ""
        self.web_url = ""
        self.proc: subprocess.Popen[bytes] | None = None
        self._socket: Any = None

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def start(self) -> "MeshcatServer":
        cmd = [sys.executable, "-m", "ilc_pin.viewer._serve", "--port", str(self.requested_port),
               "--parent-pid", str(os.getpid())]
        # Own session: Ctrl-C reaches only us, and we stop the server in order.
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                                     stdin=subprocess.DEVNULL, start_new_session=True,
                                     env=_child_env())
        try:
            info = self._read_startup()
        except BaseException:
            self.stop()
            raise
        self.port, self.zmq_url, self.web_url = int(info["port"]), info["zmq_url"], info["web_url"]
        if self.port != self.requested_port:
            log.info("port %d is busy: serving on port %d", self.requested_port, self.port)
        return self

    def _read_startup(self) -> dict[str, str]:
        assert self.proc is not None and self.proc.stdout is not None
        info: dict[str, str] = {}
        deadline = time.monotonic() + START_TIMEOUT_S
        while "web_url" not in info:
            ready, _, _ = select.select([self.proc.stdout], [], [], 0.1)
            line = self.proc.stdout.readline().decode(errors="replace").strip() if ready else ""
            if not line:
                if self.proc.poll() is not None or time.monotonic() > deadline:
                    raise ViewerError("the meshcat server did not start (exit code "
                                      f"{self.proc.poll()}); is meshcat installed? "
                                      "`pip install meshcat`")
                continue
            key, _, value = line.partition("=")
            if key == "error":
                raise ViewerError(f"the meshcat server could not start: {value}; "
                                  "free some ports (it tries 1000 from --port and from "
                                  "6000 for ZMQ) or try another --port")
            info[key] = value
        return info

    def send(self, commands: list[dict[str, Any]]) -> None:
        """Send lowered meshcat commands (as from `draw.Recorder`), in order."""
        import umsgpack
        import zmq

        if self._socket is None:
            self._socket = zmq.Context.instance().socket(zmq.REQ)
            self._socket.setsockopt(zmq.LINGER, 0)
            self._socket.connect(self.zmq_url)
        for c in commands:
            self._socket.send_multipart([c["type"].encode(), c.get("path", "").encode(),
                                         umsgpack.packb(c)])
            self._socket.recv()

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def stop(self, timeout: float = 3.0) -> None:
        """Stop the server process by its pid (SIGTERM, then SIGKILL) and reap it."""
        if self._socket is not None:
            self._socket.close(linger=0)
            self._socket = None
        if self.proc is None or self.proc.poll() is not None:
            return
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(timeout)
        finally:
            if self.proc.stdout:
                self.proc.stdout.close()

    def __enter__(self) -> "MeshcatServer":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _child_env() -> dict[str, str]:
    """Our environment, with the folder holding ilc_pin first on PYTHONPATH (the server
    runs `python -m ilc_pin.viewer._serve`, which must find this same package)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in [env.get("PYTHONPATH")] if p])
    return env
