"""Bring the ICRA18 dataset into a store: garments, imported labels, one import session per cloth, one
iteration file per trial. Resumable and idempotent: a trial whose file exists is only (re)indexed, labels
equal to the stored imported ones are not written again, so importing twice adds nothing.

Trials are converted (decode, perceive, write the HDF5 file atomically) in this process or, with jobs > 1,
in spawned worker processes; every catalog write happens here, in one process, so the catalog sees one
writer. A trial that is missing or corrupt becomes a `Problem` in the report and is skipped.
"""

from __future__ import annotations

import multiprocessing
import os
import tempfile
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

from clothcli.errors import ClothError, DatasetError, LabelError, RecordingError
from clothcli.importers.icra18.labels import convert_labels
from clothcli.importers.icra18.metadata import Metadata, Problem, TrialEntry, parse_metadata
from clothcli.importers.icra18.source import TrialLocation, clear_scratch, index_dataset, materialize
from clothcli.importers.icra18.trial import RIG_NAME, SENSOR_ID, SOURCE, TrialError, TrialIdentity, convert_trial
from clothcli.schema import Schema
from clothcli.store import durable
from clothcli.store.catalog import Catalog
from clothcli.store.check import settle_temp
from clothcli.store.recording import (
    IterationRecord,
    is_partial,
    iteration_filename,
    read_iteration,
    write_iteration_file,
)

AUTHOR = "icra18"
SESSION_KIND = "import"


def session_id_for(garment_id: int) -> str:
    """Fixed, not time-stamped: a second import must find the first one's session."""
    return f"g{garment_id:04d}-i-{SOURCE}"


@dataclass(frozen=True)
class TrialOutcome:
    """What a worker sends back: the iteration index row's fields, or why the trial was skipped."""

    entry: TrialEntry
    path: str
    error: str = ""
    already_there: bool = False
    staged: str = ""  # the fsynced temporary file the importing process commits (store/durable.py)
    session_id: str = ""
    iteration_index: int = 0
    garment_id: int = 0
    contact: bool = False
    contact_score: float = 0.0
    outcome: str = ""
    n_frames: int = 0
    sensor_id: str = ""
    started_at: str = ""
    finished_at: str = ""

    @property
    def iteration_id(self) -> str:
        return f"{self.session_id}/{self.iteration_index}"


@dataclass
class ImportReport:
    trials_listed: int = 0
    imported: int = 0
    already_imported: int = 0
    garments_created: int = 0
    labels_written: int = 0
    problems: list[Problem] = field(default_factory=list)

    @property
    def not_imported(self) -> int:
        """Listed trials that are not in the store after this run (each has a problem row)."""
        return self.trials_listed - self.imported - self.already_imported


ProgressFn = Callable[[str], None]


def _outcome_of(entry: TrialEntry, path: Path, rec: IterationRecord, already_there: bool = False,
                staged: str = "") -> TrialOutcome:
    return TrialOutcome(
        entry, str(path), already_there=already_there, staged=staged, session_id=rec.session_id,
        iteration_index=rec.iteration_index, garment_id=rec.garment_id, contact=rec.contact,
        contact_score=rec.contact_score, outcome=rec.outcome,
        n_frames=len(rec.frame_time_s),  # not rec.n_frames: a metadata-only read has no frames
        sensor_id=rec.sensor_id, started_at=rec.started_at, finished_at=rec.finished_at,
    )


def convert_and_write(location: TrialLocation, who: TrialIdentity, path: str, committer_pid: int) -> TrialOutcome:
    """One trial, start to a staged (written, fsynced) file. Runs in a worker process: no catalog access here.

    The temporary file is named for the importing process (`committer_pid`), which commits it: a
    `data check --fix` beside the import sees a live writer until the commit.
    """
    scratch = Path(tempfile.mkdtemp(prefix="clothcli-icra18-")) if location.tar_path else None
    try:
        folder = materialize(location, scratch) if scratch else Path(location.folder or "")
        rec = convert_trial(folder, who)
        if Path(path).exists():  # another import got there first
            return _outcome_of(who.entry, Path(path), rec, already_there=True)
        staged = durable.stage(path, lambda tmp: write_iteration_file(tmp, rec), pid=committer_pid)
        return _outcome_of(who.entry, Path(path), rec, staged=str(staged))
    except (TrialError, ClothError, OSError) as exc:
        return TrialOutcome(who.entry, path, error=str(exc))
    finally:
        if scratch is not None:
            clear_scratch(scratch)


class Icra18Importer:
    def __init__(self, catalog: Catalog, schema: Schema, garment_offset: int = 0):
        self.catalog = catalog
        self.schema = schema
        self.garment_offset = garment_offset

    def garment_id(self, cloth: int) -> int:
        return self.garment_offset + cloth

    # ---- catalog rows ----------------------------------------------------------------------------
    def check_no_foreign_garments(self, meta: Metadata) -> None:
        for cloth in sorted({e.cloth for e in meta.entries}):
            existing = self.catalog.garment(self.garment_id(cloth))
            if existing is not None and existing["source"] != SOURCE:
                raise DatasetError(
                    f"garment {self.garment_id(cloth)} already exists in {self.catalog.root} as a "
                    f"{existing['source']!r} garment; import into another --data folder or pass --garment-offset"
                )

    def ensure_garments(self, meta: Metadata, report: ImportReport) -> None:
        split_of = {e.cloth: e.split for e in meta.entries}
        for cloth, split in sorted(split_of.items()):
            gid = self.garment_id(cloth)
            if self.catalog.ensure_garment(gid, source=SOURCE, name=f"icra18 cloth {cloth}", split=split):
                report.garments_created += 1
            elif (self.catalog.garment(gid) or {}).get("split") != split:
                self.catalog.set_garment_split(gid, split)

    def ensure_labels(self, meta: Metadata, report: ImportReport) -> None:
        for cloth in sorted({e.cloth for e in meta.entries}):
            raw = meta.cloth_labels.get(cloth)
            if raw is None:
                report.problems.append(Problem(f"cloth {cloth}", "no labels in cloth_metadata.json; unlabelled"))
                continue
            try:
                labels = convert_labels(raw, self.schema)
            except LabelError as exc:
                report.problems.append(Problem(f"cloth {cloth}", f"labels not imported: {exc}"))
                continue
            gid = self.garment_id(cloth)
            if self.catalog.labels(gid, self.schema, kinds=("imported",)) != labels:
                self.catalog.set_labels(gid, labels, self.schema, kind="imported", author=AUTHOR)
                report.labels_written += 1

    def ensure_sessions(self, meta: Metadata, origin: str) -> None:
        planned: dict[int, int] = {}
        for e in meta.entries:
            planned[e.cloth] = planned.get(e.cloth, 0) + 1
        for cloth, n in sorted(planned.items()):
            gid = self.garment_id(cloth)
            sid = session_id_for(gid)
            if self.catalog.session(sid) is None:
                self.catalog.create_session(sid, gid, SESSION_KIND, RIG_NAME, None, SENSOR_ID, n,
                                            {"source": SOURCE, "dataset": origin, "cloth_index": cloth})
            for stale in self.catalog.session_dir(gid, sid).glob(".*"):
                if is_partial(stale):  # left by a killed import
                    settle_temp(self.catalog, stale)

    def index_outcome(self, out: TrialOutcome) -> bool:
        """Commit a staged trial through the store's one commit, or index one already there; True if new."""
        if out.already_there or not out.staged:
            self.catalog.add_iteration(out, Path(out.path))
            return False
        try:
            self.catalog.commit_iteration(out, Path(out.path), staged=Path(out.staged))
        except RecordingError:  # another import published it meanwhile
            Path(out.staged).unlink(missing_ok=True)
            self.catalog.add_iteration(out, Path(out.path))
            return False
        return True

    def finish_sessions(self, meta: Metadata) -> None:
        by_cloth: dict[int, list[TrialEntry]] = {}
        for e in meta.entries:
            by_cloth.setdefault(e.cloth, []).append(e)
        for cloth, entries in by_cloth.items():
            sid = session_id_for(self.garment_id(cloth))
            done = all(self.trial_path(e).exists() for e in entries)
            status = "finished" if done else "interrupted"
            if (self.catalog.session(sid) or {}).get("status") != status:
                self.catalog.set_session_status(sid, status)

    # ---- trials ----------------------------------------------------------------------------------
    def trial_path(self, entry: TrialEntry) -> Path:
        gid = self.garment_id(entry.cloth)
        return self.catalog.session_dir(gid, session_id_for(gid)) / iteration_filename(entry.trial)

    def identity(self, entry: TrialEntry) -> TrialIdentity:
        gid = self.garment_id(entry.cloth)
        return TrialIdentity(gid, session_id_for(gid), entry)

    def run(self, path: str | Path, jobs: int = 1, on_total: Callable[[int], None] | None = None,
            on_trial: ProgressFn | None = None) -> ImportReport:
        index = index_dataset(path)
        meta = parse_metadata(index.documents)
        report = ImportReport(trials_listed=len(meta.entries), problems=list(meta.problems))
        report.problems += [Problem(Path(index.origin).name, note) for note in index.notes]
        self.check_no_foreign_garments(meta)
        self.ensure_garments(meta, report)
        self.ensure_labels(meta, report)
        self.ensure_sessions(meta, str(path))
        todo: list[tuple[TrialLocation, TrialIdentity, str, int]] = []
        indexed = {self.catalog.root / row.path for row in self.catalog.iterations()}
        for entry in sorted(meta.entries, key=lambda e: (e.cloth, e.trial)):
            target = self.trial_path(entry)
            if target in indexed and target.exists():
                report.already_imported += 1
            elif target.exists():
                self._reindex_existing(entry, target, report)
            elif (entry.cloth, entry.trial) not in index.trials:
                report.problems.append(Problem(f"cloth {entry.cloth} trial {entry.trial}",
                                               f"trial folder Data/{entry.cloth}/{entry.trial} is missing"))
            else:
                todo.append((index.trials[(entry.cloth, entry.trial)], self.identity(entry), str(target),
                             os.getpid()))
        if on_total:
            on_total(len(todo))
        try:
            for out in _converted(todo, jobs):
                where = f"cloth {out.entry.cloth} trial {out.entry.trial}"
                if out.error:
                    report.problems.append(Problem(where, out.error))
                else:
                    new = self.index_outcome(out)
                    report.already_imported += not new
                    report.imported += new
                if on_trial:
                    on_trial(where)
        finally:
            self.finish_sessions(meta)
        return report

    def _reindex_existing(self, entry: TrialEntry, target: Path, report: ImportReport) -> None:
        """A finished file from an earlier run: make sure it is indexed (a crash may fall between the two)."""
        try:
            rec = read_iteration(target, frames=False)
        except RecordingError as exc:
            report.problems.append(Problem(f"cloth {entry.cloth} trial {entry.trial}", str(exc)))
            return
        self.catalog.add_iteration(_outcome_of(entry, target, rec, already_there=True), target)
        report.already_imported += 1


def _converted(todo: list[tuple[TrialLocation, TrialIdentity, str, int]], jobs: int) -> Iterator[TrialOutcome]:
    """Each trial's outcome as it finishes: in-process for one job, else a spawned pool (no forked threads)."""
    if jobs <= 1 or len(todo) <= 1:
        for args in todo:
            yield convert_and_write(*args)
        return
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        pending: set[Future[TrialOutcome]] = set()
        queue = iter(todo)
        try:
            for args in queue:  # keep at most 2 per worker in flight: bounded memory on 6616 trials
                pending.add(pool.submit(convert_and_write, *args))
                if len(pending) >= 2 * jobs:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    yield from (f.result() for f in done)
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                yield from (f.result() for f in done)
        except BaseException:
            for f in pending:
                f.cancel()
            raise
