"""The SQLite catalog at the dataset root: garments, labels, sessions, the iteration index and reviews.

Recordings are the truth for what was measured; the catalog is the index over them plus what people
decided (labels, review verdicts), both kept with full history. `reindex` rebuilds the iteration index
from the files. WAL mode and a busy timeout let several collecting processes share it.
"""

from __future__ import annotations

import json
import secrets
import sqlite3
import time
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from clothcli.errors import CatalogError, RecordingError
from clothcli.schema import Schema
from clothcli.store import durable

CATALOG_VERSION = 1
CATALOG_FILENAME = "catalog.sqlite"
RECORDINGS_DIR = "recordings"
LABEL_KINDS = ("person", "imported", "sim_truth")  # precedence: a person's label wins
VERDICTS = ("valid", "invalid")
# a person took a verdict back (undo on the review page): the iteration counts as unreviewed again; the
# history keeps the verdict and its withdrawal
VERDICT_WITHDRAWN = "withdrawn"

_SCHEMA_SQL = """
CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS garments (
  garment_id INTEGER PRIMARY KEY,
  source TEXT NOT NULL,               -- 'sim', 'real', 'icra18'
  name TEXT NOT NULL DEFAULT '',
  sim_seed INTEGER,
  split TEXT,                         -- original split of an imported dataset ('train' / 'test')
  created_at TEXT NOT NULL
);
CREATE TABLE IF NOT EXISTS labels (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  garment_id INTEGER NOT NULL REFERENCES garments(garment_id),
  property TEXT NOT NULL,
  class_index INTEGER NOT NULL,
  class_key TEXT NOT NULL,
  kind TEXT NOT NULL,                 -- 'person', 'imported', 'sim_truth'
  author TEXT NOT NULL,
  schema_version INTEGER NOT NULL,
  schema_hash TEXT NOT NULL,
  created_at TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS labels_by_garment ON labels(garment_id, property, kind, id);
CREATE TABLE IF NOT EXISTS sessions (
  session_id TEXT PRIMARY KEY,
  garment_id INTEGER NOT NULL REFERENCES garments(garment_id),
  kind TEXT NOT NULL,                 -- 'collect', 'explore', 'import'
  rig_name TEXT NOT NULL,
  seed INTEGER,
  sensor_id TEXT NOT NULL DEFAULT '',
  planned_iterations INTEGER,
  status TEXT NOT NULL,               -- 'running', 'finished', 'interrupted', 'aborted'
  config_json TEXT NOT NULL DEFAULT '{}',
  started_at TEXT NOT NULL,
  finished_at TEXT
);
CREATE TABLE IF NOT EXISTS iterations (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  session_id TEXT NOT NULL REFERENCES sessions(session_id),
  iteration_index INTEGER NOT NULL,
  garment_id INTEGER NOT NULL,
  path TEXT NOT NULL UNIQUE,          -- relative to the dataset root
  contact INTEGER NOT NULL,
  contact_score REAL NOT NULL,
  outcome TEXT NOT NULL,
  n_frames INTEGER NOT NULL,
  sensor_id TEXT NOT NULL,
  started_at TEXT NOT NULL,
  finished_at TEXT NOT NULL,
  UNIQUE(session_id, iteration_index)
);
CREATE INDEX IF NOT EXISTS iterations_by_garment ON iterations(garment_id);
CREATE TABLE IF NOT EXISTS reviews (
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  iteration_id INTEGER NOT NULL REFERENCES iterations(id),
  verdict TEXT NOT NULL,              -- 'valid', 'invalid', 'withdrawn' (undone: unreviewed again)
  source TEXT NOT NULL,               -- 'person', 'auto' (accepted automatic verdict)
  author TEXT NOT NULL,
  note TEXT NOT NULL DEFAULT '',
  created_at TEXT NOT NULL
);
CREATE INDEX IF NOT EXISTS reviews_by_iteration ON reviews(iteration_id, id);
"""


def utc_now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="milliseconds")


def make_session_id(garment_id: int, kind: str = "collect") -> str:
    """Sortable and unique across processes: g0042-c-20261212T121900-1a2b."""
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S")
    return f"g{garment_id:04d}-{kind[0]}-{stamp}-{secrets.token_hex(2)}"


@dataclass(frozen=True)
class IterationRow:
    id: int
    session_id: str
    iteration_index: int
    garment_id: int
    path: str
    contact: bool
    contact_score: float
    outcome: str
    n_frames: int
    sensor_id: str
    started_at: str
    finished_at: str
    review_verdict: str | None  # the latest review, if any
    review_source: str | None

    @property
    def ref(self) -> str:
        return f"{self.session_id}/{self.iteration_index}"

    @property
    def effective_valid(self) -> bool:
        """The success flag used everywhere: the person's verdict where there is one, else the automatic one."""
        if self.review_verdict is not None:
            return self.review_verdict == "valid"
        return self.contact

    @property
    def review_state(self) -> str:
        """'valid', 'invalid' (reviewed) or 'unreviewed'."""
        return self.review_verdict or "unreviewed"


_ITER_SELECT = """
SELECT i.id, i.session_id, i.iteration_index, i.garment_id, i.path, i.contact, i.contact_score, i.outcome,
       i.n_frames, i.sensor_id, i.started_at, i.finished_at,
       CASE WHEN r.verdict = 'withdrawn' THEN NULL ELSE r.verdict END,
       CASE WHEN r.verdict = 'withdrawn' THEN NULL ELSE r.source END
FROM iterations i
LEFT JOIN reviews r ON r.id = (SELECT MAX(id) FROM reviews WHERE iteration_id = i.id)
"""


class Catalog:
    """One open catalog. Every write is its own committed transaction: a crash loses nothing decided."""

    def __init__(self, root: Path, conn: sqlite3.Connection):
        self.root = root
        self.conn = conn

    # ---- opening -------------------------------------------------------------------------------
    @classmethod
    def open(cls, root: str | Path, create: bool = True) -> Catalog:
        root_path = Path(root)
        db = root_path / CATALOG_FILENAME
        if not db.exists() and not create:
            raise CatalogError(f"no catalog at {db}; collect or import data first (or pass --data DIR)")
        root_path.mkdir(parents=True, exist_ok=True)
        try:
            conn = sqlite3.connect(db, timeout=60.0, isolation_level=None)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA busy_timeout = 60000")
            conn.execute("PRAGMA journal_mode = WAL")
            conn.execute("PRAGMA synchronous = FULL")
            conn.execute("PRAGMA foreign_keys = ON")
            cls._migrate(conn, db)
        except sqlite3.DatabaseError as exc:
            raise CatalogError(f"{db}: not a readable catalog ({exc})") from None
        return cls(root_path, conn)

    @staticmethod
    def _migrate(conn: sqlite3.Connection, db: Path) -> None:
        has_meta = conn.execute("SELECT name FROM sqlite_master WHERE type='table' AND name='meta'").fetchone()
        if has_meta:
            row = conn.execute("SELECT value FROM meta WHERE key='catalog_version'").fetchone()
            version = int(row[0]) if row else 0
            if version > CATALOG_VERSION:
                raise CatalogError(
                    f"{db}: catalog version {version} was written by a newer clothcli "
                    f"(this one reads up to {CATALOG_VERSION}); upgrade clothcli"
                )
        _retry(lambda: conn.executescript("BEGIN IMMEDIATE;" + _SCHEMA_SQL + "COMMIT;"))
        _retry(lambda: conn.execute(
            "INSERT OR IGNORE INTO meta(key, value) VALUES ('catalog_version', ?)", (str(CATALOG_VERSION),)
        ))

    def close(self) -> None:
        self.conn.close()

    def __enter__(self) -> Catalog:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _write(self, sql: str, params: tuple = ()) -> sqlite3.Cursor:
        return _retry(lambda: self.conn.execute(sql, params))

    def _write_many_atomic(self, *batches: tuple[str, list[tuple]]) -> None:
        """Run (sql, rows) batches as ONE transaction, all or none, retried while another writer holds the lock."""

        def run() -> None:
            with self.conn:
                self.conn.execute("BEGIN IMMEDIATE")
                for sql, rows in batches:
                    self.conn.executemany(sql, rows)

        _retry(run)

    # ---- garments ------------------------------------------------------------------------------
    def ensure_garment(self, garment_id: int, source: str, name: str = "", sim_seed: int | None = None,
                       split: str | None = None) -> bool:
        """Create the garment if it is new; True if it was created."""
        cur = self._write(
            "INSERT OR IGNORE INTO garments(garment_id, source, name, sim_seed, split, created_at) "
            "VALUES (?, ?, ?, ?, ?, ?)",
            (int(garment_id), source, name, sim_seed, split, utc_now()),
        )
        return cur.rowcount == 1

    def set_garment_split(self, garment_id: int, split: str | None) -> None:
        self._write("UPDATE garments SET split = ? WHERE garment_id = ?", (split, int(garment_id)))

    def garment(self, garment_id: int) -> dict[str, Any] | None:
        row = self.conn.execute("SELECT * FROM garments WHERE garment_id = ?", (int(garment_id),)).fetchone()
        return dict(row) if row else None

    def garments(self) -> list[dict[str, Any]]:
        return [dict(r) for r in self.conn.execute("SELECT * FROM garments ORDER BY garment_id")]

    # ---- labels --------------------------------------------------------------------------------
    def set_labels(self, garment_id: int, labels: dict[str, int], schema: Schema, kind: str = "person",
                   author: str = "") -> None:
        self.set_labels_many({int(garment_id): labels}, schema, kind=kind, author=author)

    def set_labels_many(self, labels_by_garment: dict[int, dict[str, int]], schema: Schema, kind: str = "person",
                        author: str = "") -> None:
        """Label several garments in ONE transaction (a CSV import): all or none. New garments are 'real'."""
        if kind not in LABEL_KINDS:
            raise CatalogError(f"label kind {kind!r} is not one of {LABEL_KINDS}")
        now, who = utc_now(), author or _user()
        rows = [
            (int(garment_id), key, int(idx), schema.get(key).classes[int(idx)].key, kind, who,
             schema.version, schema.content_hash, now)
            for garment_id, labels in labels_by_garment.items()
            for key, idx in labels.items()
        ]
        garments = [(int(g), "real", "", None, None, now) for g in labels_by_garment]
        self._write_many_atomic(
            ("INSERT OR IGNORE INTO garments(garment_id, source, name, sim_seed, split, created_at) "
             "VALUES (?, ?, ?, ?, ?, ?)", garments),
            ("INSERT INTO labels(garment_id, property, class_index, class_key, kind, author, "
             "schema_version, schema_hash, created_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", rows),
        )

    def labels(self, garment_id: int, schema: Schema, kinds: tuple[str, ...] = LABEL_KINDS) -> dict[str, int]:
        """The current label of each property: the newest label of the highest-precedence kind.

        Labels made under another schema hash are ignored: their class indices may mean something else.
        """
        return {key: int(row["class_index"]) for key, row in self.label_rows(garment_id, schema, kinds).items()}

    def label_rows(self, garment_id: int, schema: Schema,
                   kinds: tuple[str, ...] = LABEL_KINDS) -> dict[str, dict[str, Any]]:
        """The label row behind each current label (kind, author, time), same precedence as `labels`."""
        out: dict[str, dict[str, Any]] = {}
        for kind in reversed([k for k in LABEL_KINDS if k in kinds]):
            for row in self.conn.execute(
                "SELECT * FROM labels WHERE garment_id = ? AND kind = ? AND schema_hash = ? ORDER BY id",
                (int(garment_id), kind, schema.content_hash),
            ):
                out[row["property"]] = dict(row)
        return out

    def label_kinds(self, garment_id: int) -> set[str]:
        return {r[0] for r in self.conn.execute("SELECT DISTINCT kind FROM labels WHERE garment_id = ?",
                                                (int(garment_id),))}

    def label_history(self, garment_id: int) -> list[dict[str, Any]]:
        return [dict(r) for r in self.conn.execute(
            "SELECT * FROM labels WHERE garment_id = ? ORDER BY id", (int(garment_id),))]

    # ---- sessions ------------------------------------------------------------------------------
    def create_session(self, session_id: str, garment_id: int, kind: str, rig_name: str, seed: int | None,
                       sensor_id: str, planned_iterations: int | None, config: dict[str, Any],
                       started_at: str | None = None) -> None:
        self._write(
            "INSERT INTO sessions(session_id, garment_id, kind, rig_name, seed, sensor_id, planned_iterations, "
            "status, config_json, started_at) VALUES (?, ?, ?, ?, ?, ?, ?, 'running', ?, ?)",
            (session_id, int(garment_id), kind, rig_name, seed, sensor_id, planned_iterations,
             json.dumps(config, default=str), started_at or utc_now()),
        )

    def set_session_status(self, session_id: str, status: str, finished_at: str | None = None) -> None:
        finished = (finished_at or utc_now()) if status != "running" else None
        self._write("UPDATE sessions SET status = ?, finished_at = ? WHERE session_id = ?",
                    (status, finished, session_id))

    def session(self, session_id: str) -> dict[str, Any] | None:
        row = self.conn.execute("SELECT * FROM sessions WHERE session_id = ?", (session_id,)).fetchone()
        if row is None:
            return None
        out = dict(row)
        out["config"] = json.loads(out.pop("config_json") or "{}")
        return out

    def sessions(self, garment_id: int | None = None) -> list[dict[str, Any]]:
        sql, params = "SELECT session_id FROM sessions", ()
        if garment_id is not None:
            sql, params = sql + " WHERE garment_id = ?", (int(garment_id),)
        return [self.session(r[0]) for r in self.conn.execute(sql + " ORDER BY started_at", params)]

    def next_iteration_index(self, session_id: str) -> int:
        row = self.conn.execute("SELECT MAX(iteration_index) FROM iterations WHERE session_id = ?",
                                (session_id,)).fetchone()
        return 0 if row[0] is None else int(row[0]) + 1

    # ---- iterations ----------------------------------------------------------------------------
    def session_dir(self, garment_id: int, session_id: str) -> Path:
        return self.root / RECORDINGS_DIR / f"g{int(garment_id):04d}" / session_id

    def add_iteration(self, rec: Any, path: Path, n_frames: int | None = None) -> int:
        """Index a finished iteration file (an IterationRecord and where it lies). Idempotent by path.

        For files already in place (reindex, `--fix`, a resumed import); new iterations enter the store
        through `commit_iteration`. `n_frames` is for a record read without its frames; by default
        `rec.n_frames`.
        """
        rel = self._relative(path)
        self._write(
            "INSERT OR IGNORE INTO iterations(session_id, iteration_index, garment_id, path, contact, contact_score, "
            "outcome, n_frames, sensor_id, started_at, finished_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            _iteration_values(rec, rel, n_frames),
        )
        row = self.conn.execute("SELECT id FROM iterations WHERE path = ?", (rel,)).fetchone()
        if row is None:  # the insert was ignored: SESSION/INDEX is taken by another file
            raise CatalogError(f"iteration {rec.iteration_id} is already indexed for another file than {rel}")
        return int(row[0])

    def commit_iteration(self, rec: Any, final: Path, write: Any = None, staged: Path | None = None,
                         n_frames: int | None = None) -> int:
        """The one way a new iteration enters the store (collect, explore, import): its file and its row.

        The protocol: the file is written under its temporary name and fsynced (`write(temp)`, or a file a
        worker already `staged`), the write lock is taken (waiting for other writers happens here, while
        the temporary name says a live process owns it), the row is inserted, the file renamed into place
        and its folder fsynced, and only then the transaction is committed. So a crash leaves nothing, a
        temporary file of a dead writer, or a finished file without a row (`--resume` and `data check
        --fix` index it); never a row without its file. A failed COMMIT is rolled back; the finished file
        stays for `--fix` to index. Returns the row id.
        """
        final = Path(final)
        if final.exists():
            raise RecordingError(f"{final} exists; finished iteration files are never rewritten")
        rel = self._relative(final)
        if staged is None:
            staged = durable.stage(final, write)
        try:
            _retry(lambda: self.conn.execute("BEGIN IMMEDIATE"))  # the busy timeout applies: other writers
            try:
                cur = self.conn.execute(
                    "INSERT INTO iterations(session_id, iteration_index, garment_id, path, contact, contact_score,"
                    " outcome, n_frames, sensor_id, started_at, finished_at) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    _iteration_values(rec, rel, n_frames))
                durable.fault_point("inserted")
                durable.publish(staged, final, replace=False)
            except sqlite3.IntegrityError:
                self._rollback()
                raise CatalogError(f"iteration {rec.iteration_id} is already indexed (for another file than "
                                   f"{rel}, or its session is unknown)") from None
            except FileExistsError:
                self._rollback()
                raise RecordingError(f"{final} exists; finished iteration files are never rewritten") from None
            except BaseException:
                self._rollback()
                raise
            try:
                durable.fault_point("commit")
                self.conn.execute("COMMIT")
            except BaseException as exc:
                self._rollback()
                if not isinstance(exc, (sqlite3.Error, OSError)):
                    raise
                raise CatalogError(f"{rel}: the catalog refused to commit its row ({exc}); the file is kept, "
                                   "`clothcli data check --fix` indexes it") from None
            durable.fault_point("committed")
            return int(cur.lastrowid)
        finally:
            staged.unlink(missing_ok=True)  # still there only if it was never published

    def _rollback(self) -> None:
        """End a failed transaction (a failed COMMIT can leave it open, holding the write lock)."""
        if self.conn.in_transaction:
            try:
                self.conn.execute("ROLLBACK")
            except sqlite3.Error:
                pass  # SQLite rolled it back itself

    def _relative(self, path: Path) -> str:
        return str(Path(path).resolve().relative_to(self.root.resolve()))

    def update_iteration_index(self, iteration_id: int, rec: Any, n_frames: int) -> None:
        """Make an index row agree with its file (the file is the truth); its id, and so its reviews, stay."""
        try:
            self._update_iteration_index(iteration_id, rec, n_frames)
        except sqlite3.IntegrityError:
            raise CatalogError(f"iteration {rec.iteration_id} is already indexed for another file") from None

    def _update_iteration_index(self, iteration_id: int, rec: Any, n_frames: int) -> None:
        self._write(
            "UPDATE iterations SET session_id = ?, iteration_index = ?, garment_id = ?, contact = ?, "
            "contact_score = ?, outcome = ?, n_frames = ?, sensor_id = ?, started_at = ?, finished_at = ? "
            "WHERE id = ?",
            (rec.session_id, int(rec.iteration_index), int(rec.garment_id), int(bool(rec.contact)),
             float(rec.contact_score), rec.outcome, int(n_frames), rec.sensor_id, rec.started_at,
             rec.finished_at, int(iteration_id)),
        )

    def iterations(self, garment_id: int | None = None, session_id: str | None = None) -> list[IterationRow]:
        where, params = [], []
        if garment_id is not None:
            where.append("i.garment_id = ?")
            params.append(int(garment_id))
        if session_id is not None:
            where.append("i.session_id = ?")
            params.append(session_id)
        sql = _ITER_SELECT + (" WHERE " + " AND ".join(where) if where else "") + " ORDER BY i.id"
        return [_iter_row(r) for r in self.conn.execute(sql, params)]

    def iteration(self, ref: str | int) -> IterationRow:
        """An iteration by id (`17`), by `SESSION/INDEX`, or by file path."""
        text = str(ref).strip()
        if text.isdigit():
            row = self.conn.execute(_ITER_SELECT + " WHERE i.id = ?", (int(text),)).fetchone()
        elif text.endswith(".h5"):
            p = Path(text)
            try:
                rel = str(p.resolve().relative_to(self.root.resolve())) if p.is_absolute() or p.exists() else text
            except ValueError:  # a file outside the dataset root is not in this catalog
                raise CatalogError(f"{text}: not under the dataset root {self.root}") from None
            row = self.conn.execute(_ITER_SELECT + " WHERE i.path = ?", (rel,)).fetchone()
        elif "/" in text and text.rsplit("/", 1)[1].isdigit():
            session_id, index = text.rsplit("/", 1)
            row = self.conn.execute(_ITER_SELECT + " WHERE i.session_id = ? AND i.iteration_index = ?",
                                    (session_id, int(index))).fetchone()
        else:
            raise CatalogError(f"{ref!r} is not an iteration reference (an id, SESSION/INDEX, or a .h5 path)")
        if row is None:
            raise CatalogError(f"no iteration {ref!r} in the catalog at {self.root}")
        return _iter_row(row)

    def iteration_path(self, row: IterationRow) -> Path:
        return self.root / row.path

    def remove_iteration_index(self, iteration_id: int) -> None:
        """Drop an index row whose file is gone (used by reindex); its reviews stay in history.

        The reviews' foreign key would refuse the delete, so it is lifted for this one statement; ids are
        AUTOINCREMENT and never reused, so a kept review can never attach to another iteration.
        """
        self.conn.execute("PRAGMA foreign_keys = OFF")
        try:
            self._write("DELETE FROM iterations WHERE id = ?", (int(iteration_id),))
        finally:
            self.conn.execute("PRAGMA foreign_keys = ON")

    # ---- reviews -------------------------------------------------------------------------------
    def add_review(self, iteration_id: int, verdict: str, source: str = "person", author: str = "",
                   note: str = "") -> None:
        if verdict not in VERDICTS:
            raise CatalogError(f"verdict {verdict!r} is not one of {', '.join(VERDICTS)}")
        self._write(
            "INSERT INTO reviews(iteration_id, verdict, source, author, note, created_at) VALUES (?, ?, ?, ?, ?, ?)",
            (int(iteration_id), verdict, source, author or _user(), note, utc_now()),
        )

    def add_reviews(self, reviews: list[tuple[int, str, str, str, str]],
                    expect_latest: dict[int, int | None] | None = None) -> list[int]:
        """Record (iteration_id, verdict, source, author, note) verdicts in ONE transaction: all or none.

        Returns the new review ids, in order. With `expect_latest` ({iteration_id: review id or None}),
        a review is only added where that iteration's latest review is still the expected one (checked
        inside the same write transaction, so a verdict another reviewer committed meanwhile is never
        overridden); the skipped ones get id None.
        """
        for _, verdict, *_rest in reviews:
            if verdict not in (*VERDICTS, VERDICT_WITHDRAWN):
                raise CatalogError(f"verdict {verdict!r} is not one of {', '.join(VERDICTS)}")
        now, user = utc_now(), _user()
        rows = [(int(i), v, src, author or user, note, now) for i, v, src, author, note in reviews]
        ids: list[int | None] = []

        def insert() -> None:
            ids.clear()
            with self.conn:
                self.conn.execute("BEGIN IMMEDIATE")
                for row in rows:
                    if expect_latest is not None and self._latest_review_id(row[0]) != expect_latest.get(row[0]):
                        ids.append(None)
                        continue
                    ids.append(self.conn.execute(
                        "INSERT INTO reviews(iteration_id, verdict, source, author, note, created_at) "
                        "VALUES (?, ?, ?, ?, ?, ?)", row).lastrowid)

        _retry(insert)
        return ids

    def _latest_review_id(self, iteration_id: int) -> int | None:
        row = self.conn.execute("SELECT MAX(id) FROM reviews WHERE iteration_id = ?", (int(iteration_id),)).fetchone()
        return None if row[0] is None else int(row[0])

    def reviews_since(self, review_id: int) -> list[dict[str, Any]]:
        """Every review recorded after `review_id`, oldest first (what a watching page has not seen)."""
        return [dict(r) for r in self.conn.execute("SELECT * FROM reviews WHERE id > ? ORDER BY id", (int(review_id),))]

    def last_review_id(self) -> int:
        return int(self.conn.execute("SELECT COALESCE(MAX(id), 0) FROM reviews").fetchone()[0])

    def review_counts(self, garment_id: int | None = None, session_id: str | None = None) -> dict[str, int]:
        """Iterations by review state ('valid', 'invalid', 'unreviewed') and by `effective_valid`."""
        rows = self.iterations(garment_id=garment_id, session_id=session_id)
        counts = {"valid": 0, "invalid": 0, "unreviewed": 0}
        for row in rows:
            counts[row.review_state] += 1
        counts["effective_valid"] = sum(r.effective_valid for r in rows)
        counts["effective_invalid"] = len(rows) - counts["effective_valid"]
        counts["total"] = len(rows)
        return counts

    def review_history(self, iteration_id: int) -> list[dict[str, Any]]:
        return [dict(r) for r in self.conn.execute(
            "SELECT * FROM reviews WHERE iteration_id = ? ORDER BY id", (int(iteration_id),))]


def _iteration_values(rec: Any, rel: str, n_frames: int | None) -> tuple:
    return (rec.session_id, int(rec.iteration_index), int(rec.garment_id), rel, int(bool(rec.contact)),
            float(rec.contact_score), rec.outcome, int(rec.n_frames if n_frames is None else n_frames),
            rec.sensor_id, rec.started_at, rec.finished_at)


def _iter_row(r: sqlite3.Row) -> IterationRow:
    return IterationRow(
        id=int(r[0]), session_id=r[1], iteration_index=int(r[2]), garment_id=int(r[3]), path=r[4],
        contact=bool(r[5]), contact_score=float(r[6]), outcome=r[7], n_frames=int(r[8]), sensor_id=r[9],
        started_at=r[10], finished_at=r[11], review_verdict=r[12], review_source=r[13],
    )


def _user() -> str:
    import getpass

    try:
        return getpass.getuser()
    except Exception:  # noqa: BLE001 - no passwd entry in some containers
        return "unknown"


def _retry(fn: Any, attempts: int = 20) -> Any:
    """Run a write, retrying while another process holds the write lock beyond the busy timeout."""
    for attempt in range(attempts):
        try:
            return fn()
        except sqlite3.OperationalError as exc:
            if "locked" not in str(exc) and "busy" not in str(exc):
                raise
            if attempt == attempts - 1:
                raise CatalogError(f"catalog is locked by another process ({exc})") from None
            time.sleep(0.05 * (attempt + 1))
    return None
