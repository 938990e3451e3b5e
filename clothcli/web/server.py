"""Serving the review page from the `clothcli review --web` process: uvicorn on a socket we bind ourselves.

Binding first (port 0 picks a free one) means the URL printed is the one that works, and a taken port is
one clear line. uvicorn runs the Starlette app on this thread until Ctrl-C; `ReviewServer.start_thread`
runs it in the background instead (tests, benchmarks).
"""

from __future__ import annotations

import errno
import signal
import socket
import threading
from dataclasses import dataclass
from urllib.parse import quote

import uvicorn

from clothcli.errors import ClothError
from clothcli.web.app import ReviewSite, build_app
from clothcli.web.security import new_token


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def bind(host: str, port: int) -> socket.socket:
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise ClothError(f"port {port} on {host} is in use; pick another with --port (0: any free port)") from None
        raise ClothError(f"cannot listen on {host}:{port} ({exc.strerror or exc})") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def url_host(host: str) -> str:
    """The host part of the URL to print: a wildcard address is reached through loopback on this machine."""
    if host in ("0.0.0.0", ""):
        return "127.0.0.1"
    if host == "::":
        return "[::1]"
    return f"[{host}]" if ":" in host else host


@dataclass
class ReviewServer:
    site: ReviewSite
    host: str = "127.0.0.1"
    port: int = 0

    def __post_init__(self) -> None:
        self.token = new_token()
        self.sock = bind(self.host, self.port)
        self.port = int(self.sock.getsockname()[1])
        config = uvicorn.Config(build_app(self.site, self.token), log_level="warning", access_log=False,
                                lifespan="off", timeout_graceful_shutdown=3)
        self.server = uvicorn.Server(config)
        self._thread: threading.Thread | None = None

    @property
    def base_url(self) -> str:
        return f"http://{url_host(self.host)}:{self.port}"

    @property
    def url(self) -> str:
        return f"{self.base_url}/?token={quote(self.token)}"

    def serve_forever(self) -> None:
        """Serve on this thread until Ctrl-C or SIGTERM, then release everything (the drawing processes too).

        uvicorn shuts down gracefully on both and then re-raises the signal to the handler that was there
        before it; for SIGTERM that is made a KeyboardInterrupt, so the `finally` below runs instead of the
        default handler ending the process at once.
        """
        previous = signal.signal(signal.SIGTERM, _interrupt)
        try:
            self.server.run(sockets=[self.sock])
        finally:
            signal.signal(signal.SIGTERM, previous)
            self.close()

    def start_thread(self) -> ReviewServer:
        # uvicorn installs its signal handlers only on the main thread: a background server leaves them alone
        self._thread = threading.Thread(target=self.server.run, kwargs={"sockets": [self.sock]}, daemon=True,
                                        name="review-web")
        self._thread.start()
        while not self.server.started and self._thread.is_alive():
            self._thread.join(0.01)
        return self

    def stop(self) -> None:
        self.server.should_exit = True
        if self._thread is not None:
            self._thread.join(10)
        self.close()

    def close(self) -> None:
        self.sock.close()
        self.site.close()
