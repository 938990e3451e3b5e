"""Contact sheets on disk: one PNG per iteration, named after its session and index."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from clothcli.errors import ClothError, RecordingError
from clothcli.review.inspect import Inspection, attributes, inspect_row, sheet_title
from clothcli.store.catalog import Catalog, IterationRow
from clothcli.viz.sheet import render_contact_sheet


def sheet_filename(session_id: str, iteration_index: int) -> str:
    return f"{session_id}_{iteration_index:04d}.png"


def render_sheet(insp: Inspection, out_path: Path) -> Path:
    return render_contact_sheet(insp.rec, insp.analysis, sheet_title(insp), attributes(insp), out_path)


@dataclass
class ExportResult:
    written: list[Path] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (iteration ref, reason)


def export_sheets(catalog: Catalog, rows: list[IterationRow], out_dir: Path,
                  on_done: Callable[[IterationRow], None] | None = None) -> ExportResult:
    """A sheet per row; an unreadable recording is reported and skipped, the others are still written."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise ClothError(f"{out_dir} exists and is not a folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    result = ExportResult()
    for row in rows:
        try:
            insp = inspect_row(catalog, row)
            result.written.append(render_sheet(insp, out_dir / sheet_filename(row.session_id, row.iteration_index)))
        except RecordingError as exc:
            result.failed.append((row.ref, str(exc)))
        if on_done is not None:
            on_done(row)
    return result
