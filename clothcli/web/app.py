"""The review page's routes (Starlette): the grid's pages, verdicts, undo, changes, pictures by catalog id.

The queue (the iterations this page reviews) is fixed when the server starts, as in the terminal review,
so pages do not shift while verdicts are given; each row's state is read from the catalog on every
request, so verdicts from another tab or a terminal review show up (the page polls `/api/changes`).

One thread owns the catalog connection (SQLite connections stay on their thread) and runs every catalog
read and write in order; a verdict is answered only after its transaction committed. Pictures are drawn
by a pool of processes and cached under the dataset root; concurrent requests for one picture share one
rendering.
"""

from __future__ import annotations

import asyncio
import json
import math
from concurrent.futures import Executor, ThreadPoolExecutor
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.routing import Route

from clothcli.errors import ClothError
from clothcli.review import verdicts
from clothcli.review.export import drawing_pool
from clothcli.store.catalog import Catalog, IterationRow
from clothcli.web import render
from clothcli.web.security import TokenGate

DEFAULT_PER_PAGE = 48
MAX_NOTE_CHARS = 2000
STATIC = {"app.js": "text/javascript; charset=utf-8", "app.css": "text/css; charset=utf-8"}


@dataclass
class ReviewSite:
    """Everything the routes share: the catalog thread, the render pool, the fixed queue."""

    root: Path
    queue_ids: list[int]
    author: str
    selection: str  # what the queue is, in words (shown in the page header)
    per_page: int = DEFAULT_PER_PAGE
    jobs: int = 2
    db: ThreadPoolExecutor = field(init=False)
    pool: Executor = field(init=False)
    catalog: Catalog = field(init=False)
    inflight: dict[str, asyncio.Future] = field(default_factory=dict)
    prefetching: set[asyncio.Task] = field(default_factory=set)  # held so the loop does not drop them

    def __post_init__(self) -> None:
        self.db = ThreadPoolExecutor(max_workers=1, thread_name_prefix="review-catalog")
        self.catalog = self.db.submit(Catalog.open, self.root, False).result()
        self.queue_set = set(self.queue_ids)
        self.pool = drawing_pool(self.jobs)
        for _ in range(max(1, self.jobs)):
            self.pool.submit(render.warm)  # imports done before the first page asks for pictures

    def close(self) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)
        self.db.submit(self.catalog.close).result()
        self.db.shutdown(wait=True)

    @property
    def pages(self) -> int:
        return max(1, math.ceil(len(self.queue_ids) / self.per_page))

    async def on_db(self, fn: Any, *args: Any) -> Any:
        return await asyncio.get_running_loop().run_in_executor(self.db, fn, *args)

    # ---- catalog side (runs on the catalog thread) -------------------------------------------------
    def item(self, row: IterationRow) -> dict[str, Any]:
        history = self.catalog.review_history(row.id)
        latest = history[-1] if history else None
        return {
            "id": row.id, "ref": row.ref, "session": row.session_id, "index": row.iteration_index,
            "garment": row.garment_id, "contact": row.contact, "score": row.contact_score, "outcome": row.outcome,
            "frames": row.n_frames, "verdict": row.review_verdict, "source": row.review_source,
            "effective_valid": row.effective_valid,
            "review": None if latest is None else {k: latest[k] for k in ("id", "verdict", "source", "author",
                                                                           "note", "created_at")},
        }

    def items(self, ids: list[int]) -> list[dict[str, Any]]:
        return [self.item(self.catalog.iteration(i)) for i in ids]

    def counts(self) -> dict[str, int]:
        counts = {"valid": 0, "invalid": 0, "unreviewed": 0}
        for row in self.catalog.iterations():
            if row.id in self.queue_set:
                counts[row.review_state] += 1
        return counts

    def page_ids(self, page: int) -> list[int]:
        return self.queue_ids[page * self.per_page:(page + 1) * self.per_page]

    def page(self, page: int) -> dict[str, Any]:
        page = min(max(0, page), self.pages - 1)
        return {"page": page, "pages": self.pages, "per_page": self.per_page, "total": len(self.queue_ids),
                "selection": self.selection, "author": self.author, "items": self.items(self.page_ids(page)),
                "counts": self.counts(), "last_review_id": self.catalog.last_review_id()}

    def changes(self, since: int) -> dict[str, Any]:
        reviews = self.catalog.reviews_since(since)
        ids = sorted({int(r["iteration_id"]) for r in reviews} & self.queue_set)
        last = int(reviews[-1]["id"]) if reviews else since
        return {"last_review_id": last, "items": self.items(ids), "counts": self.counts() if ids else None}

    def record(self, ids: list[int], verdict: str, notes: dict[int, str]) -> dict[str, Any]:
        rows = [self.catalog.iteration(i) for i in ids]
        review_ids = verdicts.set_verdicts(self.catalog, rows, verdict, author=self.author, notes=notes)
        return {"review_ids": {str(r.id): rid for r, rid in zip(rows, review_ids, strict=True)},
                "items": self.items(ids), "counts": self.counts()}

    def undo(self, pairs: list[tuple[int, int]]) -> dict[str, Any]:
        result = verdicts.undo_reviews(self.catalog, pairs, author=self.author)
        ids = [i for i, _ in pairs]
        return {"undone": sorted(result.review_ids), "conflicts": result.conflicts, "items": self.items(ids),
                "counts": self.counts()}

    def lookup(self, iteration_id: int) -> tuple[IterationRow, Path, list[dict[str, Any]]]:
        row = self.catalog.iteration(iteration_id)
        return row, self.catalog.iteration_path(row), self.catalog.review_history(row.id)

    # ---- pictures ---------------------------------------------------------------------------------
    async def picture(self, key: str, fn: Any, *args: Any) -> str:
        """Run one rendering per cache file, however many requests wait for it."""
        future = self.inflight.get(key)
        if future is None:
            future = asyncio.ensure_future(asyncio.get_running_loop().run_in_executor(self.pool, fn, *args))
            self.inflight[key] = future
            future.add_done_callback(lambda _f: self.inflight.pop(key, None))
        return await asyncio.shield(future)

    async def thumbnail(self, iteration_id: int) -> Path:
        _row, path, _history = await self.on_db(self.lookup, iteration_id)
        out = self.root / render.CACHE_DIR / _cache_name(path, "thumb")
        if not out.exists():
            await self.picture(out.name, render.render_thumbnail, str(path), str(out))
        return out

    async def sheet(self, iteration_id: int) -> Path:
        row, path, history = await self.on_db(self.lookup, iteration_id)
        latest = history[-1]["id"] if history else 0
        out = self.root / render.CACHE_DIR / _cache_name(path, "sheet", f"review {latest}")
        if not out.exists():
            await self.picture(out.name, render.render_sheet, str(path), row, history, str(out))
        return out

    def prefetch(self, page: int) -> None:
        """Start the pictures of this page and the next (in that order): paging on finds them drawn."""
        for p in (page, page + 1):
            for iteration_id in self.page_ids(p) if 0 <= p < self.pages else []:
                task = asyncio.ensure_future(_quietly(self.thumbnail(iteration_id)))
                self.prefetching.add(task)
                task.add_done_callback(self.prefetching.discard)


def _cache_name(path: Path, kind: str, extra: str = "") -> str:
    try:
        return render.cache_name(path, kind, extra)
    except OSError:
        raise ClothError(f"{path}: no such recording") from None


async def _quietly(coro: Any) -> None:
    try:
        await coro
    except Exception:  # noqa: BLE001 - a prefetch failure shows when the page asks for that picture
        pass


def _int(value: Any, what: str) -> int:
    try:
        return int(value)
    except (TypeError, ValueError):
        raise ClothError(f"{what} must be an integer, got {value!r}") from None


async def _json_body(request: Request) -> dict[str, Any]:
    try:
        body = json.loads(await request.body())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise ClothError("the request body is not JSON") from None
    if not isinstance(body, dict):
        raise ClothError("the request body must be a JSON object")
    return body


def build_app(site: ReviewSite, token: str) -> TokenGate:
    """The ASGI app: Starlette routes behind the token gate."""
    index_html = resources.files("clothcli.web").joinpath("static/index.html").read_text("utf-8")

    async def index(request: Request) -> Response:
        return HTMLResponse(index_html.replace("{{TOKEN}}", token))

    async def static(request: Request) -> Response:
        name = request.path_params["name"]
        if name not in STATIC:
            return Response("not found", 404)
        body = resources.files("clothcli.web").joinpath(f"static/{name}").read_bytes()
        return Response(body, media_type=STATIC[name])

    async def page(request: Request) -> Response:
        number = _int(request.query_params.get("page", "0"), "page")
        data = await site.on_db(site.page, number)
        site.prefetch(data["page"])
        return JSONResponse(data)

    async def changes(request: Request) -> Response:
        return JSONResponse(await site.on_db(site.changes, _int(request.query_params.get("since", "0"), "since")))

    async def verdict(request: Request) -> Response:
        body = await _json_body(request)
        ids = [_int(i, "iteration id") for i in body.get("ids", [])]
        if not ids:
            raise ClothError("no iterations named")
        outside = [i for i in ids if i not in site.queue_set]
        if outside:
            raise ClothError(f"iterations {outside} are not in this review's queue")
        notes = {_int(k, "iteration id"): str(v)[:MAX_NOTE_CHARS] for k, v in (body.get("notes") or {}).items()}
        return JSONResponse(await site.on_db(site.record, ids, verdicts.check_verdict(str(body.get("verdict", ""))),
                                             notes))

    async def undo(request: Request) -> Response:
        body = await _json_body(request)
        pairs = [(_int(p[0], "iteration id"), _int(p[1], "review id")) for p in body.get("undo", [])
                 if isinstance(p, list | tuple) and len(p) == 2]
        if not pairs or any(i not in site.queue_set for i, _ in pairs):
            raise ClothError("name [iteration id, review id] pairs of this review's queue to undo")
        return JSONResponse(await site.on_db(site.undo, pairs))

    async def iteration(request: Request) -> Response:
        iteration_id = request.path_params["iteration_id"]
        row, path, history = await site.on_db(site.lookup, iteration_id)
        attributes = await asyncio.get_running_loop().run_in_executor(site.pool, render.describe, str(path), row,
                                                                      history)
        item = await site.on_db(site.item, row)
        return JSONResponse({"item": item, "attributes": attributes, "history": history})

    async def thumb(request: Request) -> Response:
        return FileResponse(await site.thumbnail(request.path_params["iteration_id"]), media_type="image/jpeg")

    async def sheet(request: Request) -> Response:
        return FileResponse(await site.sheet(request.path_params["iteration_id"]), media_type="image/png")

    async def user_error(request: Request, exc: Exception) -> Response:
        return JSONResponse({"error": str(exc)}, status_code=422)

    app = Starlette(
        routes=[
            Route("/", index),
            Route("/static/{name}", static),
            Route("/api/page", page),
            Route("/api/changes", changes),
            Route("/api/verdict", verdict, methods=["POST"]),
            Route("/api/undo", undo, methods=["POST"]),
            Route("/api/iteration/{iteration_id:int}", iteration),
            Route("/thumb/{iteration_id:int}", thumb),
            Route("/sheet/{iteration_id:int}", sheet),
        ],
        exception_handlers={ClothError: user_error},
    )
    return TokenGate(app, token)
