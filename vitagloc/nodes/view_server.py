"""The live view's web server: one static page (shipped in `view_static/`) and the fleet as
server-sent events, a frame at most every FRAME_PERIOD with what changed.

Plain `http.server` threads, no framework: `/` the page, `/view.js`, `/view.css`,
`/events` the stream (a `snapshot` event first, then `frame` events), `/state.json` the
snapshot once. A client that cannot keep up (its queue of frames is full) gets a fresh
snapshot instead of the frames it missed, so a slow browser never holds the others back.
"""

from __future__ import annotations

import json
import queue
import sys
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any

from vitagloc.nodes.fleet_state import FleetState

FRAME_PERIOD = 0.05  # s: at most 20 frames a second go to the page
CLIENT_QUEUE = 100  # frames waiting per client before it is sent a snapshot instead
MAX_CLIENTS = 32
KEEPALIVE = 10.0  # s: a comment line on a quiet stream, so that proxies keep it open
SOCKET_TIMEOUT = 30.0  # s a request may take to arrive, or a write to a stalled browser
STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/index.html": ("index.html", "text/html; charset=utf-8"),
    "/view.js": ("view.js", "text/javascript; charset=utf-8"),
    "/view.css": ("view.css", "text/css; charset=utf-8"),
}
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
RESYNC = "resync"  # put in a client's queue when frames were dropped for it


def _static(name: str) -> bytes:
    return (resources.files("vitagloc.nodes") / "view_static" / name).read_bytes()


def _dumps(d: dict[str, Any]) -> bytes:
    return json.dumps(d, separators=(",", ":"), allow_nan=False).encode("utf-8")


class _HTTPServer(ThreadingHTTPServer):
    """http.server's threads, but a browser that leaves mid-request is counted, not printed
    with a traceback (socketserver's default), and any other failure of one request is one
    line on stderr: the view goes on either way."""

    daemon_threads = True
    connections_lost = 0
    request_errors = 0

    def handle_error(self, request: Any, client_address: Any) -> None:
        exc = sys.exc_info()[1]
        if isinstance(exc, (ConnectionError, TimeoutError)):
            self.connections_lost += 1
            return
        self.request_errors += 1
        print(
            f"vitagloc view: a request from {client_address[0]} failed: {exc!r}",
            file=sys.stderr,
            flush=True,
        )


class ViewServer:
    """Serves the page and streams `state`'s frames to every connected browser."""

    def __init__(self, state: FleetState, host: str = "127.0.0.1", port: int = 8080) -> None:
        self.state = state
        self.host = host
        self._clients: list[queue.Queue[bytes | str]] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.frames_sent = 0
        self.resyncs = 0
        self.pages = {path: (_static(name), ctype) for path, (name, ctype) in STATIC.items()}
        self.httpd = _HTTPServer((host, port), self._handler())
        self.port = int(self.httpd.server_address[1])
        self._threads = [
            threading.Thread(target=self.httpd.serve_forever, name="view-http", daemon=True),
            threading.Thread(target=self._broadcast, name="view-frames", daemon=True),
        ]

    @property
    def url(self) -> str:
        """Where the page is."""
        host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        return f"http://{host}:{self.port}/"

    def start(self) -> None:
        """Serve from background threads."""
        for t in self._threads:
            t.start()

    def close(self) -> None:
        """Stop serving and end every stream."""
        self._stop.set()
        self.httpd.shutdown()
        self.httpd.server_close()
        with self._lock:
            for q in self._clients:
                q.put_nowait(b"")  # wakes the handler, which then sees the stop flag
        for t in self._threads:
            t.join(timeout=5)

    def _broadcast(self) -> None:
        while not self._stop.wait(FRAME_PERIOD):
            frame = self.state.frame(time.time())
            if frame is None:
                continue
            data = b"event: frame\ndata: " + _dumps(frame) + b"\n\n"
            with self._lock:
                clients = list(self._clients)
            for q in clients:
                try:
                    q.put_nowait(data)
                except queue.Full:
                    self._resync(q)
            self.frames_sent += 1

    def _resync(self, q: queue.Queue[bytes | str]) -> None:
        """Empty a client's queue and have it start again from a snapshot."""
        self.resyncs += 1
        while True:
            try:
                q.get_nowait()
            except queue.Empty:
                break
        q.put_nowait(RESYNC)

    def _allowed_host(self, host_header: str | None) -> bool:
        """Whether a request's Host is this server (a page elsewhere that makes the browser
        call a loopback address, DNS rebinding, is refused)."""
        if self.host not in LOOPBACK_HOSTS:
            return True
        if not host_header:
            return False
        name = host_header.rsplit(":", 1)[0] if not host_header.endswith("]") else host_header
        return name in LOOPBACK_HOSTS

    def _handler(self) -> type[BaseHTTPRequestHandler]:
        server = self

        class Handler(BaseHTTPRequestHandler):
            server_version = "vitagloc-view"
            protocol_version = "HTTP/1.1"
            timeout = SOCKET_TIMEOUT  # a client that sends nothing, or reads nothing, is let go

            def log_message(self, format: str, *args: Any) -> None:
                pass  # a request per page load is not news

            def _send(self, status: HTTPStatus, body: bytes, ctype: str) -> None:
                self.send_response(status)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.send_header("X-Content-Type-Options", "nosniff")
                self.send_header(
                    "Content-Security-Policy", "default-src 'self'; frame-ancestors 'none'"
                )
                self.end_headers()
                self.wfile.write(body)

            def do_GET(self) -> None:
                if not server._allowed_host(self.headers.get("Host")):
                    self._send(HTTPStatus.FORBIDDEN, b"wrong Host\n", "text/plain")
                    return
                path = self.path.split("?", 1)[0]
                if path in server.pages:
                    body, ctype = server.pages[path]
                    self._send(HTTPStatus.OK, body, ctype)
                elif path == "/state.json":
                    snap = server.state.snapshot(time.time())
                    self._send(HTTPStatus.OK, _dumps(snap), "application/json")
                elif path == "/events":
                    self._events()
                else:
                    self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")

            def _events(self) -> None:
                q: queue.Queue[bytes | str] = queue.Queue(maxsize=CLIENT_QUEUE)
                with server._lock:
                    if len(server._clients) >= MAX_CLIENTS:
                        busy = b"too many viewers\n"
                        self._send(HTTPStatus.SERVICE_UNAVAILABLE, busy, "text/plain")
                        return
                    server._clients.append(q)
                try:
                    self.send_response(HTTPStatus.OK)
                    self.send_header("Content-Type", "text/event-stream")
                    self.send_header("Cache-Control", "no-store")
                    self.send_header("Connection", "close")
                    self.end_headers()
                    self.close_connection = True
                    self._snapshot()
                    while not server._stop.is_set():
                        try:
                            item = q.get(timeout=KEEPALIVE)
                        except queue.Empty:
                            self.wfile.write(b": keepalive\n\n")
                            self.wfile.flush()
                            continue
                        if item == RESYNC:
                            self._snapshot()
                        elif isinstance(item, bytes) and item:
                            self.wfile.write(item)
                            self.wfile.flush()
                except (BrokenPipeError, ConnectionResetError, TimeoutError):
                    pass  # the browser left, or stopped reading
                finally:
                    with server._lock:
                        server._clients.remove(q)

            def _snapshot(self) -> None:
                snap = server.state.snapshot(time.time())
                self.wfile.write(b"event: snapshot\ndata: " + _dumps(snap) + b"\n\n")
                self.wfile.flush()

        return Handler
