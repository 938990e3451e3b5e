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
    from clothcli.viz.frames import encode_jpeg, thumbnail_rgb

    if not Path(out).exists():
        frames, background, max_contact = thumbnail_frames(recording)
        write_atomic(Path(out), encode_jpeg(thumbnail_rgb(frames, background, max_contact)))
    return out


def thumbnail_frames(recording: str) -> tuple[Any, Any, int]:
    """(frames, background, max-contact index) for the thumbnail, decoding as few frames as it can.

    The collection stored the max-contact frame of its contact verdict (`x_max_contact_index`): then only
    the frames the thumbnail shows are decoded (a few of ~25), the slow part of drawing one. Otherwise
    (imported or older files) every frame is read and judged, as `show` does.
    """
    import numpy as np

    from clothcli.errors import RecordingError
    from clothcli.perception.contact import judge_contact
    from clothcli.store.recording import open_iteration, read_iteration
    from clothcli.viz.frames import STRIP_FRAMES, sample_frame_indices

    try:
        with open_iteration(recording) as h5:
            stored = h5.attrs.get("x_max_contact_index")
            frames_ds = h5["gelsight/frames"]
            n = int(frames_ds.shape[0])
            if stored is not None and 0 <= int(stored) < n:
                index = int(stored)
                shown = sorted(set(sample_frame_indices(n, STRIP_FRAMES, index)) | {index})
                frames = np.zeros(frames_ds.shape, np.uint8)  # only the shown ones are decoded
                for i in shown:
                    frames[i] = _frame(frames_ds, i)
                return frames, h5["gelsight/background"][()], index
    except (KeyError, OSError, ValueError, RuntimeError) as exc:
        raise RecordingError(f"{recording}: damaged recording ({exc})") from None
    rec = read_iteration(recording)
    return rec.frames_rgb, rec.background_rgb, judge_contact(rec.frames_rgb, rec.background_rgb).max_contact_index


def _frame(frames_ds: Any, index: int) -> Any:
    """One frame: its deflate chunk inflated by ISA-L (about twice h5py's zlib), else through h5py."""
    import numpy as np

    try:
        from isal import isal_zlib
    except ImportError:  # pragma: no cover - isal is a dependency
        return frames_ds[index]
    one_chunk = frames_ds.chunks == (1, *frames_ds.shape[1:])
    if not one_chunk or frames_ds.compression != "gzip" or frames_ds.shuffle or frames_ds.fletcher32:
        return frames_ds[index]
    mask, raw = frames_ds.id.read_direct_chunk((index, 0, 0, 0))
    if mask != 0:  # the filter was skipped for this chunk: let HDF5 decode it
        return frames_ds[index]
    return np.frombuffer(isal_zlib.decompress(raw), np.uint8).reshape(frames_ds.shape[1:])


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
