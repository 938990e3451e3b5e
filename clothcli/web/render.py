"""What the review page's worker processes draw: thumbnails, contact sheets, an iteration's attributes.

Functions here run in a process pool (spawned: nothing inherited from the server's threads) and take
plain arguments: the recording's absolute path, its catalog row and review history. They never touch the
catalog; the server's one catalog thread does. Pictures go through `clothcli.viz` (the one renderer).

Cache: `<dataset root>/cache/review/`, one file per (recording, what it shows, renderer version), written
atomically (temporary name, rename), so two servers on one dataset or a crash never leave half a file.
A recording is never rewritten, so its path, size and mtime name its pictures; a contact sheet shows the
review state too, so its name also holds the latest review id.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from clothcli.store.catalog import IterationRow

RENDER_VERSION = 1  # bump when a picture changes: old cache files are then simply not used
CACHE_DIR = Path("cache") / "review"


def cache_name(recording: Path, kind: str, extra: str = "") -> str:
    """`<kind>-<hash>.<ext>` from the recording's path, size and mtime (a changed file gets a new name)."""
    st = recording.stat()
    key = f"{RENDER_VERSION}|{recording.resolve()}|{st.st_size}|{st.st_mtime_ns}|{extra}"
    ext = "jpg" if kind == "thumb" else "png"
    return f"{kind}-{hashlib.sha1(key.encode()).hexdigest()[:20]}.{ext}"


def write_atomic(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def warm() -> int:
    """Import what rendering needs (the first request then waits for no imports); the worker's pid."""
    import clothcli.perception.contact  # noqa: F401
    import clothcli.store.recording  # noqa: F401
    import clothcli.viz.frames  # noqa: F401

    return os.getpid()


def render_thumbnail(recording: str, out: str) -> str:
    """The grid picture of one iteration (JPEG) at `out`, unless it is there already."""
    from clothcli.perception.contact import judge_contact
    from clothcli.store.recording import read_iteration
    from clothcli.viz.frames import encode_jpeg, thumbnail_rgb

    if not Path(out).exists():
        rec = read_iteration(recording)
        verdict = judge_contact(rec.frames_rgb, rec.background_rgb)
        image = thumbnail_rgb(rec.frames_rgb, rec.background_rgb, verdict.max_contact_index)
        write_atomic(Path(out), encode_jpeg(image))
    return out


def render_sheet(recording: str, row: IterationRow, history: list[dict[str, Any]], out: str) -> str:
    """The contact sheet (PNG) of `show` and `review --export`, at `out`, unless it is there already."""
    from clothcli.review.export import draw_sheet_file

    if not Path(out).exists():
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        draw_sheet_file(recording, row, history, out)
    return out


def describe(recording: str, row: IterationRow, history: list[dict[str, Any]]) -> list[tuple[str, str]]:
    """The iteration's attributes as `show` prints them (name, value)."""
    from clothcli.review.inspect import attributes, inspect_file

    insp = inspect_file(Path(recording))
    insp.row, insp.history = row, history
    return attributes(insp)
