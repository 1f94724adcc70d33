"""The studio's HTTP server: the standard library's threading server on loopback (127.0.0.1) only, handing every
request to :meth:`scaralab.studio.app.Studio.handle`."""

from __future__ import annotations

import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

from .app import Studio

__all__ = ["StudioServer", "start", "HOST"]

#: The only address the studio listens on: the page is for this machine's browser.
HOST = "127.0.0.1"

#: The largest request body accepted [bytes] (the page's requests are a few kB).
MAX_BODY = 1 << 20


def _handler(studio: Studio):
    class Handler(BaseHTTPRequestHandler):
        server_version = "scaralab-studio"

        def _answer(self, method: str) -> None:
            body = b""
            # another site's page in the same browser may send requests to 127.0.0.1: a Host that is not this
            # server's (DNS rebinding) and a POST that is not JSON (a plain form, which needs no CORS preflight) are
            # refused, so only the studio's own page can change or save the tuning
            port = self.server.server_address[1]
            if self.headers.get("Host", "") not in (f"{HOST}:{port}", f"localhost:{port}"):
                self.send_error(421, "this server answers requests for its own address only")
                return
            if method == "POST" and not self.headers.get("Content-Type", "").startswith("application/json"):
                self.send_error(415, "the studio's requests are JSON")
                return
            if method == "POST":
                n = int(self.headers.get("Content-Length") or 0)
                if n > MAX_BODY:
                    self.send_error(413, "request too large")
                    return
                body = self.rfile.read(n)
            status, kind, data = studio.handle(method, self.path, body)
            self.send_response(status)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(data)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(data)

        def do_GET(self):  # noqa: N802 - the standard library's names
            self._answer("GET")

        def do_POST(self):  # noqa: N802
            self._answer("POST")

        def log_message(self, format, *args):  # the library prints nothing
            return

    return Handler


class StudioServer(ThreadingHTTPServer):
    """A threading HTTP server on ``HOST`` for one :class:`Studio`; ``port`` 0 picks a free one."""

    daemon_threads = True

    def __init__(self, studio: Studio, port: int = 0):
        if not 0 <= int(port) <= 65535:
            raise ValueError(f"port = {port!r}: must be in 0..65535 (0: any free port)")
        self.studio = studio
        super().__init__((HOST, int(port)), _handler(studio))

    @property
    def url(self) -> str:
        return f"http://{HOST}:{self.server_address[1]}/"


def start(studio: Studio, port: int = 0) -> tuple[StudioServer, threading.Thread]:
    """Serve ``studio`` on a background thread; returns the server (``.url``; stop with ``.shutdown()``)."""
    server = StudioServer(studio, port)
    thread = threading.Thread(target=server.serve_forever, name="scaralab-studio", daemon=True)
    thread.start()
    return server, thread
