"""`data check`: every file against the catalog, every row against its file.

Errors (exit non-zero): a row whose file is missing, a file that cannot be read (corrupt, truncated, an
unknown format version), a finished file with no row (orphaned), a row that disagrees with its file, a
catalog that fails SQLite's own check.

Warnings (exit zero): a temporary `.*.partial` file left by a writer that died (SIGKILL, power loss).
A crash is allowed to leave one, it never sits under a final name and nothing reads it, so it is not
damage; `--fix` removes it, or, when a row claims its missing final file (a power loss under an older
clothcli, which committed before the rename was on the disk), puts it in place. A temporary file whose
writer is still alive is a write in progress and is left alone. Labels made under another schema hash
are also a warning: they are kept but not used.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from clothcli.errors import RecordingError
from clothcli.schema import Schema
from clothcli.store import durable
from clothcli.store.catalog import Catalog
from clothcli.store.recording import FORMAT_VERSION, verify_frames
from clothcli.store.reindex import FileFacts, index_files, read_facts, row_mismatches, scan_recordings
from clothcli.store.reindex import relative_path as _rel

ERROR, WARNING, INFO = "error", "warning", "info"


@dataclass(frozen=True)
class Finding:
    level: str  # error / warning / info
    kind: str  # missing, unreadable, orphaned, inconsistent, catalog, stray_temp, in_progress, labels
    where: str  # a path relative to the dataset root, or a garment / session
    detail: str


@dataclass
class CheckReport:
    findings: list[Finding] = field(default_factory=list)
    files: int = 0
    rows: int = 0
    orphans: list[FileFacts] = field(default_factory=list)  # readable files without a row, for --fix
    stray_temps: list[Path] = field(default_factory=list)
    format_versions: dict[int, int] = field(default_factory=dict)  # recording format version → readable files

    def count(self, level: str) -> int:
        return sum(f.level == level for f in self.findings)

    @property
    def ok(self) -> bool:
        return self.count(ERROR) == 0

    def add(self, level: str, kind: str, where: str, detail: str) -> None:
        self.findings.append(Finding(level, kind, where, detail))


def writer_alive(temp_path: Path) -> bool:
    """Whether the process named in a temporary file's name (`.iter_0003.h5.<pid>.partial`) still runs."""
    return durable.writer_alive(temp_path)


def settle_temp(catalog: Catalog, temp: Path) -> str:
    """A dead writer's temporary file: removed, or published when a row claims its missing final file.

    The second can only follow a crash of an older clothcli (it committed the row before the rename was
    on the disk): the temporary file holds the finished data, so it is put in place, never deleted.
    Returns what was done ('' for a live writer's file, left alone).
    """
    if not temp.exists() or durable.writer_alive(temp):
        return ""
    final = durable.final_of(temp)
    if final is not None and not final.exists():
        row = catalog.conn.execute("SELECT id FROM iterations WHERE path = ?", (_rel(catalog, final),)).fetchone()
        if row is not None:
            try:
                read_facts(temp)
                verify_frames(temp)
            except RecordingError:
                pass  # not the finished data after all: the row stays missing, check reports it
            else:
                durable.publish(temp, final, replace=False)
                return f"recovered {_rel(catalog, final)} from its temporary file"
    temp.unlink(missing_ok=True)
    return f"removed {_rel(catalog, temp)}"


def check_dataset(catalog: Catalog, schema: Schema | None = None, every_frame: bool = False,
                  advance: Callable[[], None] | None = None) -> CheckReport:
    """Open every file and compare it with the catalog; `advance` is called once per file or row."""
    report = CheckReport()
    _check_sqlite(catalog, report)
    finished, partial = scan_recordings(catalog.root)
    rows = {row.path: row for row in catalog.iterations()}
    report.files, report.rows = len(finished), len(rows)
    on_disk = {_rel(catalog, p): p for p in finished}
    sessions = {s["session_id"]: s for s in catalog.sessions()}
    for rel, path in on_disk.items():
        _check_file(catalog, report, rel, path, rows.get(rel), sessions, every_frame)
        if advance is not None:
            advance()
    for rel, row in rows.items():
        if rel not in on_disk:
            state = "" if row.review_verdict is None else f" (reviewed {row.review_verdict})"
            report.add(ERROR, "missing", rel, f"indexed as {row.ref}{state} but the file is gone; "
                       "`clothcli data reindex` drops the row")
            if advance is not None:
                advance()
    for temp in partial:
        rel = _rel(catalog, temp)
        if writer_alive(temp):
            report.add(INFO, "in_progress", rel, "a write in progress (its process is running)")
        else:
            report.stray_temps.append(temp)
            report.add(WARNING, "stray_temp", rel, "temporary file of an interrupted write, never under a final "
                       "name. `clothcli data check --fix` removes it (or puts it in place if a row claims it)")
    if schema is not None:
        _check_labels(catalog, schema, report)
    return report


def _check_file(catalog: Catalog, report: CheckReport, rel: str, path: Path, row, sessions: dict,
                every_frame: bool) -> None:
    try:
        facts = read_facts(path)
        verify_frames(path, every_frame=every_frame)
    except RecordingError as exc:
        report.add(ERROR, "unreadable", rel, str(exc).removeprefix(f"{path}: "))
        return
    version = facts.record.format_version
    report.format_versions[version] = report.format_versions.get(version, 0) + 1
    if version < FORMAT_VERSION:
        report.add(INFO, "old_format", rel, f"recording format {version} (this clothcli writes {FORMAT_VERSION}): "
                   "read as it is; its frames decode slower and its per-frame contact is computed once, into "
                   "the training cache")
    if row is None:
        report.orphans.append(facts)
        report.add(ERROR, "orphaned", rel, f"{facts.record.iteration_id} has no catalog row; "
                   "`clothcli data check --fix` or `data reindex` indexes it")
        return
    problems = row_mismatches(row, facts)
    session = sessions.get(row.session_id)
    if session is None:
        problems.append(f"session {row.session_id} has no row")
    elif int(session["garment_id"]) != row.garment_id:
        problems.append(f"session {row.session_id} is of garment {session['garment_id']}, the row says "
                        f"{row.garment_id}")
    if problems:
        report.add(ERROR, "inconsistent", rel, "; ".join(problems) + " (`clothcli data reindex` corrects the row)")


def _check_sqlite(catalog: Catalog, report: CheckReport) -> None:
    result = [r[0] for r in catalog.conn.execute("PRAGMA quick_check")]
    if result != ["ok"]:
        report.add(ERROR, "catalog", str(catalog.root / "catalog.sqlite"), "; ".join(map(str, result[:3])))


def _check_labels(catalog: Catalog, schema: Schema, report: CheckReport) -> None:
    for garment_id, n, hashes in catalog.conn.execute(
        "SELECT garment_id, COUNT(*), GROUP_CONCAT(DISTINCT schema_hash) FROM labels WHERE schema_hash != ? "
        "GROUP BY garment_id ORDER BY garment_id", (schema.content_hash,)
    ):
        report.add(WARNING, "labels", f"garment {garment_id}",
                   f"{n} label(s) made under schema hash {hashes}, not the current {schema.content_hash}: "
                   "kept in history, not used")


def fix_dataset(catalog: Catalog, report: CheckReport) -> list[str]:
    """Remove stray temporary files and index orphaned files; never touches a finished file. What was done."""
    done = []
    for temp in report.stray_temps:
        if what := settle_temp(catalog, temp):
            done.append(what)
    if report.orphans:
        added, conflicts = index_files(catalog, report.orphans)
        done.append(f"indexed {added} orphaned file(s)")
        done.extend(f"not indexed {rel}: {why}" for rel, why in conflicts)
    return done
