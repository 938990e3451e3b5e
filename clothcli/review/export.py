"""Contact sheets on disk: one PNG per iteration, named after its session and index, on several processes.

`draw_sheet_file` takes plain arguments (the recording, its catalog row and review history) so worker
processes can run it without the catalog; `review --web` draws its sheets with it too.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from clothcli.errors import ClothError, RecordingError
from clothcli.review.inspect import Inspection, attributes, inspect_file, sheet_title
from clothcli.store.catalog import Catalog, IterationRow
from clothcli.viz.sheet import render_contact_sheet


def exit_with_parent(parent_pid: int) -> None:
    """A worker process's initializer: exit when the process that started it is gone (killed, even by SIGKILL),
    instead of waiting forever for work that cannot come."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(0)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def drawing_pool(jobs: int) -> ProcessPoolExecutor:
    """Spawned worker processes (nothing inherited from the caller's threads) that end with their parent."""
    return ProcessPoolExecutor(max_workers=max(1, jobs), mp_context=get_context("spawn"),
                               initializer=exit_with_parent, initargs=(os.getpid(),))


def sheet_filename(session_id: str, iteration_index: int) -> str:
    return f"{session_id}_{iteration_index:04d}.png"


def render_sheet(insp: Inspection, out_path: Path) -> Path:
    return render_contact_sheet(insp.rec, insp.analysis, sheet_title(insp), attributes(insp), out_path)


def draw_sheet_file(recording: str | Path, row: IterationRow | None, history: list[dict[str, Any]],
                    out_path: str | Path) -> Path:
    """Read, judge and draw one sheet to `out_path` (written under a temporary name, then renamed)."""
    insp = inspect_file(Path(recording))
    insp.row, insp.history = row, history
    out = Path(out_path)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.partial.png")
    try:
        render_sheet(insp, tmp)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


@dataclass
class ExportResult:
    written: list[Path] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (iteration ref, reason)


def export_sheets(catalog: Catalog, rows: list[IterationRow], out_dir: Path,
                  on_done: Callable[[IterationRow], None] | None = None, jobs: int = 1) -> ExportResult:
    """A sheet per row on `jobs` processes; an unreadable recording is reported and skipped, the others written.

    `written` and `failed` keep the rows' order whatever order the processes finish in.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ClothError(f"{out_dir} exists and is not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    tasks = [(str(catalog.iteration_path(r)), r, catalog.review_history(r.id),
              str(out_dir / sheet_filename(r.session_id, r.iteration_index))) for r in rows]
    outcome: dict[int, Path | str] = {}
    if jobs <= 1 or len(rows) <= 1:
        for pos, task in enumerate(tasks):
            outcome[pos] = _draw_or_reason(*task)
            if on_done is not None:
                on_done(rows[pos])
    else:
        with drawing_pool(min(jobs, len(rows))) as pool:
            futures = {pool.submit(_draw_or_reason, *task): pos for pos, task in enumerate(tasks)}
            for future in as_completed(futures):
                outcome[futures[future]] = future.result()
                if on_done is not None:
                    on_done(rows[futures[future]])
    result = ExportResult()
    for pos, row in enumerate(rows):
        done = outcome[pos]
        if isinstance(done, Path):
            result.written.append(done)
        else:
            result.failed.append((row.ref, done))
    return result


def _draw_or_reason(recording: str, row: IterationRow, history: list[dict[str, Any]], out: str) -> Path | str:
    try:
        return draw_sheet_file(recording, row, history, out)
    except RecordingError as exc:
        return str(exc)
