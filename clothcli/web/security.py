"""The review page's door: a random token on every request, no cross-site writes, nothing cached or framed.

Like Jupyter, the server prints its URL with a random token; the page keeps it in its own URL and sends
it with every request (query parameter for pages and images, header for the API). Writes are POSTs that
must carry the token in the `X-Clothcli-Token` header with a JSON body: another web page can neither
read the token nor send that header (a cross-origin request with a custom header needs a CORS preflight,
which this server never grants), and a plain form POST carries neither. A request without the right token
gets 403 and is never routed, so nothing is read or written for it.
"""

from __future__ import annotations

import ipaddress
import secrets
from collections.abc import Awaitable, Callable
from urllib.parse import parse_qs

TOKEN_HEADER = "x-clothcli-token"
TOKEN_PARAM = "token"
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")

SECURITY_HEADERS = [
    (b"cache-control", b"no-store"),
    (b"referrer-policy", b"no-referrer"),  # the token in the URL never leaves in a Referer
    (b"x-frame-options", b"DENY"),  # no page can frame the grid and steer its keys
    (b"x-content-type-options", b"nosniff"),
    (b"content-security-policy",
     b"default-src 'self'; img-src 'self'; style-src 'self'; script-src 'self'; frame-ancestors 'none'"),
]


def new_token() -> str:
    return secrets.token_urlsafe(24)


def is_loopback(host: str) -> bool:
    if host in LOOPBACK_HOSTS:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def exposure_warning(host: str) -> str | None:
    """The warning printed for a bind address other people can reach; None on loopback."""
    if is_loopback(host):
        return None
    return (f"warning: --host {host} serves the review page to other machines on the network; anyone who "
            f"learns the URL (its token) can record verdicts in this catalog. Use 127.0.0.1 unless you need it.")


def request_token_ok(scope: dict, token: str) -> bool:
    """The token check for one HTTP request: header or query for reads, header and JSON for writes."""
    headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope.get("headers", [])}
    given_header = headers.get(TOKEN_HEADER, "")
    if scope.get("method", "GET") not in ("GET", "HEAD"):
        content_type = headers.get("content-type", "").split(";")[0].strip().lower()
        return content_type == "application/json" and secrets.compare_digest(given_header, token)
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    given = given_header or (query.get(TOKEN_PARAM) or [""])[0]
    return secrets.compare_digest(given, token)


Send = Callable[[dict], Awaitable[None]]


class TokenGate:
    """ASGI middleware: 403 for a request without the token; security headers on every response."""

    def __init__(self, app: Callable, token: str):
        self.app = app
        self.token = token

    async def __call__(self, scope: dict, receive: Callable, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        async def send_with_headers(message: dict) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", []), *SECURITY_HEADERS]}
            await send(message)

        if not request_token_ok(scope, self.token):
            body = b"403 forbidden: this review page needs the token printed when `clothcli review --web` started\n"
            await send_with_headers({"type": "http.response.start", "status": 403,
                                     "headers": [(b"content-type", b"text/plain; charset=utf-8"),
                                                 (b"content-length", str(len(body)).encode())]})
            await send({"type": "http.response.body", "body": body})
            return
        await self.app(scope, receive, send_with_headers)
