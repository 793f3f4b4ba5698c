"""The live replay server: one result folder on 127.0.0.1, read as it is written.

    GET /            the replay page (`page.py`) with every trial written so far
    GET /poll?after=K&reason=R  JSON {"trials": [trials with index > K], "status": {...}}

/poll is a long poll: it answers as soon as a trial after K has landed or the stop reason
differs from R (JSON: "running", null) (the folder is looked at every WATCH_S), else after WAIT_S with nothing new;
the page asks again at once. So a trial shows well within a second of its file landing, and
the status line says when the run stopped and why (summary.json's stop_reason). The
server runs in a thread of the calling process (`ilc-pin view`, or `viewer.show` in a
notebook): nothing outlives that process. It answers only requests whose Host header names
the loopback interface (127.0.0.1, localhost, [::1]), with an Origin, if any, on it too: a
web page on another site that re-points its DNS name at 127.0.0.1 (DNS rebinding) gets 403.
"""

from __future__ import annotations

import errno
import json
import logging
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from typing import Any
from urllib.parse import parse_qs, urlsplit

from ilc_pin.errors import IlcError
from ilc_pin.viewer.bundle import FolderFeed
from ilc_pin.viewer.page import page

log = logging.getLogger(__name__)

HOST = "127.0.0.1"
POLL_MS = 50
WATCH_S = 0.05
WAIT_S = 10.0
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")
PORT_TRIES = 100


class ViewerError(IlcError):
    """The live server could not be started."""


def loopback_host(host: str | None) -> bool:
    """True if a Host header (name[:port], or [v6]:port) names the loopback interface."""
    if not host:
        return False
    try:
        name = urlsplit(f"//{host}").hostname
    except ValueError:  # e.g. an unclosed [ of an IPv6 address
        return False
    return name is not None and name.lower() in LOOPBACK_NAMES


def loopback_origin(origin: str | None) -> bool:
    """True if an Origin header is absent (not a browser page) or on the loopback host."""
    if origin is None:
        return True
    try:
        return loopback_host(urlsplit(origin).netloc)
    except ValueError:
        return False


class _Server(ThreadingHTTPServer):
    daemon_threads = True

    def handle_error(self, request: Any, client_address: Any) -> None:
        """A browser tab closed mid-answer is not an error worth a traceback."""
        import sys

        info = sys.exc_info()
        if isinstance(info[1], ConnectionError):
            log.debug("client %s went away: %s", client_address, info[1])
        else:
            log.warning("error answering %s", client_address, exc_info=info)


class LiveServer:
    """Serves `feed` on 127.0.0.1: port, or the next free one (0: any free port).
    `start()` returns at once; `stop()` (or `with`) shuts it down."""

    def __init__(self, feed: FolderFeed, port: int = 7000) -> None:
        if not 0 <= port <= 65535:
            raise ViewerError(f"web port {port} is not a TCP port; give one in 0..65535 "
                              "(0: any free port; a busy one moves to the next free port)")
        self.feed = feed
        self.requested_port = port
        self.lock = threading.Lock()  # the feed reads files: one request at a time
        self.httpd = self._bind(port)
        self.port = int(self.httpd.server_address[1])
        self.thread: threading.Thread | None = None
        self.stopping = threading.Event()  # ends waiting long polls

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.port}/"

    def _bind(self, port: int) -> _Server:
        handler = _handler(self)
        last: OSError | None = None
        for p in ([0] if port == 0 else range(port, min(port + PORT_TRIES, 65536))):
            try:
                return _Server((HOST, p), handler)
            except OSError as exc:
                if exc.errno != errno.EADDRINUSE:
                    raise ViewerError(f"cannot listen on {HOST}:{p}: {exc.strerror}") from exc
                last = exc
        raise ViewerError(f"ports {port} to {port + PORT_TRIES - 1} are all busy ({last}); "
                          "give another --port, or --port 0 for any free port")

    def start(self) -> LiveServer:
        self.thread = threading.Thread(target=self.httpd.serve_forever, name="ilc-pin-view",
                                       daemon=True, kwargs={"poll_interval": 0.1})
        self.thread.start()
        return self

    def alive(self) -> bool:
        return self.thread is not None and self.thread.is_alive()

    def stop(self) -> None:
        self.stopping.set()
        if self.thread is not None:
            self.httpd.shutdown()
            self.thread.join(5)
            self.thread = None
        self.httpd.server_close()

    def __enter__(self) -> LiveServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ---- answers ---------------------------------------------------------------------
    def page(self) -> bytes:
        with self.lock:
            data = self.feed.page_data()
        return page(data, {"poll_ms": POLL_MS}).encode("utf-8")

    def poll(self, after: int, reason: str | None, wait_s: float = WAIT_S) -> bytes:
        """New trials and the status, once there is news or after wait_s [s]."""
        deadline = time.monotonic() + wait_s
        while True:
            with self.lock:
                trials, status = self.feed.trials(after), self.feed.status()
            news = trials or json.dumps(status.get("stop_reason")) != reason
            if news or time.monotonic() > deadline or self.stopping.is_set():
                break
            time.sleep(WATCH_S)
        return json.dumps({"trials": trials, "status": status}, allow_nan=False).encode("utf-8")


def _handler(server: LiveServer) -> type[BaseHTTPRequestHandler]:
    class Handler(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            if not (loopback_host(self.headers.get("Host"))
                    and loopback_origin(self.headers.get("Origin"))):
                self._send(403, b"only loopback host names are served", "text/plain")
                return
            parts = urlsplit(self.path)
            try:
                if parts.path == "/":
                    self._send(200, server.page(), "text/html; charset=utf-8")
                elif parts.path == "/poll":
                    query = parse_qs(parts.query)
                    after = int(query.get("after", ["-1"])[0])
                    reason = query.get("reason", [None])[0]
                    self._send(200, server.poll(after, reason), "application/json")
                else:
                    self._send(404, b"not found", "text/plain")
            except ValueError:
                self._send(400, b"after must be a trial number", "text/plain")
            except IlcError as exc:  # e.g. the folder was removed while served
                self._send(500, str(exc).encode(), "text/plain")

        def _send(self, code: int, body: bytes, kind: str) -> None:
            self.send_response(code)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, format: str, *args: Any) -> None:
            log.debug("%s " + format, self.address_string(), *args)

    return Handler


def serve(directory: str | Path, port: int = 7000, frame: str | None = None) -> LiveServer:
    """A started server for the result folder (see `LiveServer`)."""
    return LiveServer(FolderFeed(directory, frame), port).start()
