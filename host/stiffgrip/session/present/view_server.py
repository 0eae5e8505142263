"""The live view's server (`stiffgrip session --view`): a page on 127.0.0.1 only.

`SessionView` is the `view_state.ViewState` observer with an HTTP server (standard library, a
daemon thread) that serves

    /            the page (`view_page.html`: a canvas drawn by inline script, no external files)
    /state.json  the latest published snapshot (keys in `view_state`)
    /frame.jpg   the latest camera frame with the detected marker drawn (404 before any frame)

Bound to 127.0.0.1 only; a request whose Host header is not 127.0.0.1 or localhost gets 403.
The server's threads read only what `ViewState` publishes under its lock.
"""

from __future__ import annotations

import ipaddress
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any

from .view_state import CURVE_POINTS, ViewState

LOOPBACK_HOST = "127.0.0.1"
PAGE_RESOURCE = "view_page.html"


class ViewServerError(RuntimeError):
    """The live view could not start serving (the port is taken, say)."""


def check_loopback_host(host: str) -> str:
    """host if it is an IPv4 loopback address (127.0.0.0/8); ValueError otherwise.

    The view shows a live robot and takes no login, so it is never served to other machines.
    Names ("localhost") are refused too: what a name resolves to is not ours to trust.
    """
    try:
        address = ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"the live view serves only on the loopback address {LOOPBACK_HOST}; "
                         f"{host!r} is not an IP address (give {LOOPBACK_HOST})") from None
    if address.version != 4 or not address.is_loopback:
        raise ValueError(f"the live view serves only on the loopback address {LOOPBACK_HOST}, "
                         f"never on {host} (it would reach other machines); give "
                         f"{LOOPBACK_HOST} and open the page on this machine, or tunnel to it "
                         "(ssh -L)")
    return host


def _local_host_header(host: str | None) -> bool:
    """True for a Host header naming this machine's loopback (any port: a tunnel may forward
    another port to ours)."""
    if host is None:
        return False
    if host.startswith("["):  # [IPv6]:port
        name = host[1:host.find("]")] if "]" in host else host
    else:
        name = host.rsplit(":", 1)[0]
    if name.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


class SessionView(ViewState):
    """The live view: keeps the session's latest state and serves it on 127.0.0.1.

    host: an IPv4 loopback address (anything else is a ValueError); port: 0 picks a free one
    (see `url`); refresh_s and curve_points: as `ViewState`'s. Serving starts in the
    constructor; `close()` (or leaving a `with` block) stops it.
    """

    def __init__(self, host: str = LOOPBACK_HOST, port: int = 0, *, refresh_s: float = 0.1,
                 curve_points: int = CURVE_POINTS) -> None:
        check_loopback_host(host)
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"the live view's port must be 0..65535 (0: a free one), got "
                             f"{port!r}")
        super().__init__(refresh_s=refresh_s, curve_points=curve_points)
        self._page = resources.files(__package__).joinpath(PAGE_RESOURCE).read_bytes()
        try:
            self._server = ThreadingHTTPServer((host, port), self._handler_class())
        except OSError as error:
            raise ViewServerError(f"cannot serve the live view on {host}:{port}: {error}; "
                                  "choose another port, or 0 for a free one") from None
        self._server.daemon_threads = True
        self._thread = threading.Thread(target=self._server.serve_forever,
                                        name="stiffgrip-view", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ serving
    @property
    def server_address(self) -> tuple[str, int]:
        """(host, port) the server is bound to."""
        host, port = self._server.server_address[:2]
        return str(host), int(port)

    @property
    def url(self) -> str:
        host, port = self.server_address
        return f"http://{host}:{port}/"

    def close(self) -> None:
        """Stop serving and release the port (idempotent)."""
        if self._thread.is_alive():
            self._server.shutdown()
            self._thread.join()
        self._server.server_close()

    def __enter__(self) -> SessionView:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def _handler_class(self) -> type[BaseHTTPRequestHandler]:
        view = self

        class Handler(BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                if not _local_host_header(self.headers.get("Host")):
                    # A page from elsewhere reaching us through a name that resolves to
                    # 127.0.0.1 (DNS rebinding) names its own host here.
                    self.send_error(HTTPStatus.FORBIDDEN, "the live view answers only to "
                                    "127.0.0.1 or localhost")
                    return
                path = self.path.split("?", 1)[0]
                if path in ("/", "/index.html"):
                    self._send(view._page, "text/html; charset=utf-8")
                elif path == "/state.json":
                    self._send(view.state_bytes(), "application/json")
                elif path == "/frame.jpg":
                    jpeg = view.frame_jpeg()
                    if jpeg is None:
                        self.send_error(HTTPStatus.NOT_FOUND, "no camera frame yet")
                    else:
                        self._send(jpeg, "image/jpeg")
                else:
                    self.send_error(HTTPStatus.NOT_FOUND)

            def _send(self, body: bytes, content_type: str) -> None:
                self.send_response(HTTPStatus.OK)
                self.send_header("Content-Type", content_type)
                self.send_header("Content-Length", str(len(body)))
                self.send_header("Cache-Control", "no-store")
                self.end_headers()
                self.wfile.write(body)

            def log_message(self, format: str, *args: Any) -> None:
                pass  # the terminal belongs to the session's progress, not to page polls

        return Handler
