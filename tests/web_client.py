"""A small HTTP client for the review server tests (stdlib urllib against a real server on loopback)."""

from __future__ import annotations

import json
import sys
import urllib.error
import urllib.request
from dataclasses import dataclass
from typing import Any

# the clothcli command in a child process, as the installed entry point runs it
CLOTHCLI = [sys.executable, "-c", "from clothcli.cli.app import main; main()"]


@dataclass
class Reply:
    status: int
    body: bytes
    headers: dict[str, str]

    def json(self) -> Any:
        return json.loads(self.body)


def request(url: str, method: str = "GET", body: Any = None, headers: dict[str, str] | None = None,
            raw: bytes | None = None) -> Reply:
    data = raw if raw is not None else (None if body is None else json.dumps(body).encode())
    req = urllib.request.Request(url, data=data, method=method, headers=headers or {})
    try:
        with urllib.request.urlopen(req, timeout=60) as response:
            return Reply(response.status, response.read(), {k.lower(): v for k, v in response.headers.items()})
    except urllib.error.HTTPError as exc:
        return Reply(exc.code, exc.read(), {k.lower(): v for k, v in exc.headers.items()})


class ReviewClient:
    """Calls the review API the way the page does: token in the query for reads, in a header for writes."""

    def __init__(self, base_url: str, token: str):
        self.base, self.token = base_url, token

    def get(self, path: str) -> Reply:
        sep = "&" if "?" in path else "?"
        return request(f"{self.base}{path}{sep}token={self.token}")

    def post(self, path: str, body: Any) -> Reply:
        return request(f"{self.base}{path}", "POST", body,
                       {"Content-Type": "application/json", "X-Clothcli-Token": self.token})

    def verdict(self, ids: list[int], verdict: str, notes: dict[int, str] | None = None) -> dict[str, Any]:
        reply = self.post("/api/verdict", {"ids": ids, "verdict": verdict,
                                           "notes": {str(k): v for k, v in (notes or {}).items()}})
        assert reply.status == 200, reply.body
        return reply.json()
