"""Rebuild the catalog's iteration index (and the garment and session rows it needs) from the files.

The files are the truth for what was measured: a row is added for every finished file without one, a
row that disagrees with its file is corrected in place (its id, and so its review history, stays), and
a row whose file is gone is dropped. Labels and review verdicts live only in the catalog and are kept.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

from clothcli.errors import CatalogError, RecordingError
from clothcli.store.catalog import RECORDINGS_DIR, Catalog, IterationRow
from clothcli.store.recording import IterationRecord, frame_count, is_partial, read_iteration

_SESSION_KIND_BY_LETTER = {"c": "collect", "e": "explore", "i": "import"}
_SESSION_ID_RE = re.compile(r"^g\d+-([a-z])-")


@dataclass(frozen=True)
class FileFacts:
    """What the index holds about one file, read from the file (frames not decoded)."""

    path: Path
    record: IterationRecord  # read with frames=False
    n_frames: int


@dataclass
class ReindexReport:
    files: int = 0
    added: int = 0
    updated: int = 0
    removed: int = 0
    garments_created: int = 0
    sessions_created: int = 0
    unreadable: list[tuple[str, str]] = field(default_factory=list)  # (relative path, reason)
    conflicts: list[tuple[str, str]] = field(default_factory=list)  # two files claim one SESSION/INDEX


def scan_recordings(root: Path) -> tuple[list[Path], list[Path]]:
    """(finished iteration files, temporary files of writes in flight or interrupted) under recordings/."""
    base = root / RECORDINGS_DIR
    if not base.is_dir():
        return [], []
    finished, partial = [], []
    for p in sorted(base.rglob("*")):
        if not p.is_file():
            continue
        if is_partial(p):
            partial.append(p)
        elif p.suffix == ".h5" and not p.name.startswith("."):
            finished.append(p)
    return finished, partial


def read_facts(path: Path) -> FileFacts:
    """Raises RecordingError for a file that is unreadable, truncated or of an unknown format version."""
    return FileFacts(path, read_iteration(path, frames=False), frame_count(path))


def row_mismatches(row: IterationRow, facts: FileFacts) -> list[str]:
    """Fields where the index row and the file disagree, as `field: row=… file=…`."""
    rec = facts.record
    pairs = [
        ("garment_id", row.garment_id, int(rec.garment_id)),
        ("session_id", row.session_id, rec.session_id),
        ("iteration_index", row.iteration_index, int(rec.iteration_index)),
        ("contact", row.contact, bool(rec.contact)),
        ("outcome", row.outcome, rec.outcome),
        ("n_frames", row.n_frames, facts.n_frames),
        ("sensor_id", row.sensor_id, rec.sensor_id),
        ("started_at", row.started_at, rec.started_at),
        ("finished_at", row.finished_at, rec.finished_at),
    ]
    out = [f"{name}: row={a!r} file={b!r}" for name, a, b in pairs if a != b]
    if not math.isclose(row.contact_score, float(rec.contact_score), rel_tol=1e-9, abs_tol=1e-12):
        out.append(f"contact_score: row={row.contact_score!r} file={float(rec.contact_score)!r}")
    return out


def garment_source(rec: IterationRecord) -> str:
    """Where a garment a file names comes from, for a garment row reindex has to create."""
    if "source" in rec.attrs:
        return str(rec.attrs["source"])
    return "sim" if rec.rig_name.lower().startswith("sim") else "real"


def session_kind(session_id: str, rec: IterationRecord) -> str:
    """The session's kind from its id (g0042-c-… = collect) or the file's `session_kind` attribute."""
    if "session_kind" in rec.attrs:
        return str(rec.attrs["session_kind"])
    m = _SESSION_ID_RE.match(session_id)
    return _SESSION_KIND_BY_LETTER.get(m.group(1), "collect") if m else "collect"


def ensure_parents(catalog: Catalog, facts: Iterable[FileFacts]) -> tuple[int, int]:
    """Create the garment and session rows that files name but the catalog lacks; (garments, sessions) made.

    A session made here is marked finished, spanning its files' times, with `inferred_from_files` in its
    config: how many iterations were planned, and the seed, are not in the files.
    """
    by_session: dict[str, list[IterationRecord]] = {}
    garments = sessions = 0
    for f in facts:
        if catalog.garment(f.record.garment_id) is None:
            garments += catalog.ensure_garment(f.record.garment_id, source=garment_source(f.record))
        by_session.setdefault(f.record.session_id, []).append(f.record)
    for session_id, recs in by_session.items():
        if catalog.session(session_id) is not None:
            continue
        first = recs[0]
        catalog.create_session(
            session_id, first.garment_id, session_kind(session_id, first), first.rig_name, seed=None,
            sensor_id=first.sensor_id, planned_iterations=None, config={"inferred_from_files": True},
            started_at=min(r.started_at for r in recs),
        )
        catalog.set_session_status(session_id, "finished", finished_at=max(r.finished_at for r in recs))
        sessions += 1
    return garments, sessions


def index_files(catalog: Catalog, facts: list[FileFacts]) -> tuple[int, list[tuple[str, str]]]:
    """Add index rows for files that have none (creating garment and session rows): (added, conflicts)."""
    ensure_parents(catalog, facts)
    known = {row.path for row in catalog.iterations()}
    added, conflicts = 0, []
    for f in facts:
        if relative_path(catalog, f.path) in known:
            continue
        try:
            catalog.add_iteration(f.record, f.path, n_frames=f.n_frames)
            added += 1
        except CatalogError as exc:
            conflicts.append((relative_path(catalog, f.path), str(exc)))
    return added, conflicts


def reindex(catalog: Catalog, advance: Callable[[], None] | None = None) -> ReindexReport:
    """Make the iteration index match the files under recordings/; `advance` is called once per file."""
    finished, _ = scan_recordings(catalog.root)
    report = ReindexReport(files=len(finished))
    readable: list[FileFacts] = []
    for path in finished:
        try:
            readable.append(read_facts(path))
        except RecordingError as exc:
            report.unreadable.append((relative_path(catalog, path), str(exc)))
        if advance is not None:
            advance()
    report.garments_created, report.sessions_created = ensure_parents(catalog, readable)
    rows = {row.path: row for row in catalog.iterations()}
    for f in readable:
        row = rows.get(relative_path(catalog, f.path))
        try:
            if row is None:
                catalog.add_iteration(f.record, f.path, n_frames=f.n_frames)
                report.added += 1
            elif row_mismatches(row, f):
                catalog.update_iteration_index(row.id, f.record, f.n_frames)
                report.updated += 1
        except CatalogError as exc:
            report.conflicts.append((relative_path(catalog, f.path), str(exc)))
    on_disk = {relative_path(catalog, p) for p in finished}
    for rel, row in rows.items():
        if rel not in on_disk:
            catalog.remove_iteration_index(row.id)
            report.removed += 1
    return report


def relative_path(catalog: Catalog, path: Path) -> str:
    """A path as the index stores it: relative to the dataset root."""
    return str(path.resolve().relative_to(catalog.root.resolve()))
