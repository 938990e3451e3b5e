"""The store's one commit (`Catalog.commit_iteration`, what `collect` and `explore` call through
`store_iteration`, and what the ICRA18 importer calls): its order, its failures and kills at each step.

The protocol under test: write + fsync the temporary file, rename, fsync the folder, then COMMIT. A kill
at any point leaves nothing, a dead writer's temporary file, or a finished file without a row (indexed by
`--resume` and `data check --fix`); never a row without its file, never a deleted finished file.
Kills are real SIGKILLs of real processes, placed with the CLOTHCLI_FAULT hook of store/durable.py.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sqlite3
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from factories import make_record

from clothcli.cli.app import run
from clothcli.collect.session import reconcile_session, store_iteration
from clothcli.errors import CatalogError
from clothcli.store.catalog import Catalog
from clothcli.store.recording import is_partial, iteration_filename, read_iteration, write_iteration

TESTS_DIR = Path(__file__).resolve().parent
SESSION = "g0042-c-commit"
WRITER = f"""
import dataclasses, sys
sys.path.insert(0, {str(TESTS_DIR)!r})
from factories import make_record
from clothcli.collect.session import store_iteration
from clothcli.store.catalog import Catalog

root, session_id, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
cat = Catalog.open(root)
if cat.session(session_id) is None:
    cat.ensure_garment(42, source="sim")
    cat.create_session(session_id, 42, "collect", "test", seed=0, sensor_id="test-0", planned_iterations=n,
                       config={{}})
start = cat.next_iteration_index(session_id)


class HoldFirstBegin:
    # stands for another writer holding the lock: the first BEGIN IMMEDIATE waits for the test's go

    def __init__(self, conn):
        self._conn, self._held = conn, False

    def execute(self, sql, *args):
        if sql.strip().upper().startswith("BEGIN IMMEDIATE") and not self._held:
            self._held = True
            print("waiting for the lock", flush=True)
            sys.stdin.readline()
        return self._conn.execute(sql, *args)

    def __getattr__(self, name):
        return getattr(self._conn, name)


if len(sys.argv) > 4:
    cat.conn = HoldFirstBegin(cat.conn)
print("ready", flush=True)
for i in range(start, n):
    store_iteration(cat, make_record(session_id=session_id, iteration_index=i, n_frames=6))
    print("stored", i, flush=True)
"""


def _new_session(root: Path, session_id: str = SESSION) -> Catalog:
    cat = Catalog.open(root)
    cat.ensure_garment(42, source="sim")
    cat.create_session(session_id, 42, "collect", "test", seed=0, sensor_id="test-0", planned_iterations=3,
                       config={})
    return cat


def _writer(tmp_path: Path) -> Path:
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    return script


def _assert_no_row_without_file(root: Path) -> list[int]:
    with Catalog.open(root, create=False) as cat:
        rows = cat.iterations()
        for row in rows:
            rec = read_iteration(cat.iteration_path(row))  # exists and reads whole
            assert (rec.session_id, rec.iteration_index) == (row.session_id, row.iteration_index)
        return [r.iteration_index for r in rows]


def _check_clean(root: Path, capsys) -> None:
    capsys.readouterr()
    assert run(["--data", str(root), "data", "check", "--deep"]) == 0
    assert "0 error(s), 0 warning(s)" in capsys.readouterr().out


def test_check_fix_during_a_commit_waiting_for_the_lock_leaves_the_staged_file_alone(tmp_path, capsys):
    """The collector's temporary file waits while another process holds the write lock: --fix must see a
    live writer (it deleted `.iter_N.h5.<pid>.staged.partial`, whose pid its pattern did not read)."""
    root = tmp_path / "data"
    _new_session(root).close()
    proc = subprocess.Popen([sys.executable, str(_writer(tmp_path)), str(root), SESSION, "1", "hold"],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline() == "ready\n"
        assert proc.stdout.readline() == "waiting for the lock\n"  # its file is staged
        folder = root / "recordings" / "g0042" / SESSION
        staged = [p for p in folder.glob(".*") if is_partial(p)]
        assert len(staged) == 1
        capsys.readouterr()
        assert run(["--data", str(root), "data", "check", "--fix"]) == 0
        assert "in_progress" in capsys.readouterr().out
        assert staged[0].exists()  # a live writer's file is left alone
    finally:
        proc.stdin.write("go\n")
        proc.stdin.flush()
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert _assert_no_row_without_file(root) == [0]
    _check_clean(root, capsys)


def test_the_folder_is_fsynced_after_the_rename_and_before_the_commit(tmp_path, monkeypatch):
    cat = _new_session(tmp_path / "data")
    events: list[str] = []
    real_fsync = os.fsync

    def fsync(fd):
        events.append("fsync folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "fsync file")
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", fsync)
    cat.conn.set_trace_callback(lambda sql: events.append(sql.strip().split()[0].upper())
                                if sql.strip().upper() in ("COMMIT", "BEGIN IMMEDIATE") else None)
    store_iteration(cat, make_record(session_id=SESSION, iteration_index=0, n_frames=4))
    cat.conn.set_trace_callback(None)
    begin, commit = events.index("BEGIN"), events.index("COMMIT")
    assert "fsync file" in events[:begin], events  # the data is on the disk before the lock is taken
    assert "fsync folder" in events[begin:commit], events  # the rename is on the disk before the row is

    cat.close()


def test_a_failed_commit_is_rolled_back_and_keeps_the_file(tmp_path, capsys):
    """A COMMIT refused by SQLite (a deferred foreign key: the session row is missing) leaves the
    transaction open unless it is rolled back, and an open transaction holds every other writer out."""
    root = tmp_path / "data"
    cat = _new_session(root)
    cat.conn.execute("PRAGMA defer_foreign_keys = ON")
    rec = make_record(session_id="g0042-c-nosession", iteration_index=0, n_frames=4)
    with pytest.raises((CatalogError, sqlite3.Error)) as info:
        store_iteration(cat, rec)
    assert isinstance(info.value, CatalogError) and "data check --fix" in str(info.value)
    assert not cat.conn.in_transaction
    other = sqlite3.connect(root / "catalog.sqlite", timeout=0.0, isolation_level=None)
    other.execute("BEGIN IMMEDIATE")  # the lock is free
    other.execute("ROLLBACK")
    other.close()
    final = cat.session_dir(42, "g0042-c-nosession") / iteration_filename(0)
    assert final.exists() and cat.iterations() == []  # the finished file stays, no row
    store_iteration(cat, make_record(session_id=SESSION, iteration_index=0, n_frames=4))  # the catalog works on
    cat.close()
    capsys.readouterr()
    assert run(["--data", str(root), "data", "check", "--fix"]) == 0
    assert "indexed 1 orphaned file" in capsys.readouterr().out
    _check_clean(root, capsys)


# step → what a kill (or a failure) there leaves of the iteration in flight
STEPS = {"staged": "temp", "inserted": "temp", "renamed": "file", "published": "file", "commit": "file",
         "committed": "row"}


@pytest.mark.parametrize("step", list(STEPS))
def test_sigkill_at_each_step_of_the_commit_then_resume(tmp_path, capsys, step):
    root = tmp_path / "data"
    script = _writer(tmp_path)
    env = {**os.environ, "CLOTHCLI_FAULT": f"{step}:kill:2"}  # during the second iteration's commit
    proc = subprocess.run([sys.executable, str(script), str(root), SESSION, "3"], env=env, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    folder = root / "recordings" / "g0042" / SESSION
    temps = [p for p in folder.glob(".*") if is_partial(p)]
    final = folder / iteration_filename(1)
    indexed = _assert_no_row_without_file(root)
    expected = STEPS[step]
    assert indexed == ([0, 1] if expected == "row" else [0])
    assert final.exists() == (expected in ("file", "row"))
    assert bool(temps) == (expected == "temp")
    if final.exists():
        assert read_iteration(final).n_frames == 6  # whole

    with Catalog.open(root) as cat:  # what `collect --resume` does: reconcile, then go on from the next index
        reconcile_session(cat, 42, SESSION)
        assert not [p for p in folder.glob(".*") if is_partial(p)]
        assert _assert_no_row_without_file(root) == ([0, 1] if expected in ("file", "row") else [0])
        for i in range(cat.next_iteration_index(SESSION), 3):
            store_iteration(cat, make_record(session_id=SESSION, iteration_index=i, n_frames=6))
    assert _assert_no_row_without_file(root) == [0, 1, 2]
    _check_clean(root, capsys)


@pytest.mark.parametrize("step", ["staged", "inserted", "renamed", "published", "commit"])
def test_an_injected_failure_at_each_step_leaves_a_consistent_store(tmp_path, capsys, monkeypatch, step):
    root = tmp_path / "data"
    cat = _new_session(root)
    monkeypatch.setenv("CLOTHCLI_FAULT", f"{step}:raise")
    rec = make_record(session_id=SESSION, iteration_index=0, n_frames=4)
    with pytest.raises((OSError, CatalogError)):
        store_iteration(cat, rec)
    monkeypatch.delenv("CLOTHCLI_FAULT")
    assert not cat.conn.in_transaction
    folder = cat.session_dir(42, SESSION)
    assert not [p for p in folder.glob(".*") if is_partial(p)]  # a live process cleans up after itself
    assert cat.iterations() == []
    published = (folder / iteration_filename(0)).exists()
    assert published == (STEPS[step] == "file")
    assert reconcile_session(cat, 42, SESSION) == int(published)
    if not published:
        store_iteration(cat, rec)  # the same iteration again
    assert [r.iteration_index for r in cat.iterations()] == [0]
    cat.close()
    _check_clean(root, capsys)


@pytest.mark.parametrize("how", ["resume", "check --fix"])
def test_finished_data_left_under_a_temporary_name_is_recovered(tmp_path, capsys, how):
    """After a power loss under the old order (row committed, rename not yet on the disk) the data lies
    complete under its temporary name: `--resume` and `data check --fix` put it in place, never delete it."""
    root = tmp_path / "data"
    cat = _new_session(root)
    rec = make_record(session_id=SESSION, iteration_index=0, n_frames=5)
    final = cat.session_dir(42, SESSION) / iteration_filename(0)
    write_iteration(final, rec)
    cat.add_iteration(rec, final)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    temp = final.with_name(f".{final.name}.{int(dead.stdout)}.partial")
    final.rename(temp)
    if how == "resume":
        reconcile_session(cat, 42, SESSION)
        cat.close()
    else:
        cat.close()
        capsys.readouterr()
        assert run(["--data", str(root), "data", "check", "--fix"]) == 0
        assert "fix: recovered recordings/g0042/g0042-c-commit/iter_0000.h5" in capsys.readouterr().out
    assert final.exists() and not temp.exists()
    assert read_iteration(final).n_frames == 5
    _check_clean(root, capsys)


def _durable_writes(monkeypatch) -> list[tuple[str, str]]:
    """Record fsyncs (file / folder) and renames (the temporary name's shape) of whatever runs next."""
    events: list[tuple[str, str]] = []
    real = {name: getattr(os, name) for name in ("fsync", "replace", "rename", "link")}

    def fsync(fd):
        events.append(("fsync", "folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file"))
        return real["fsync"](fd)

    def renamer(name):
        def rename(src, dst, *a, **kw):
            events.append(("rename", Path(src).name.replace(str(os.getpid()), "PID")))
            return real[name](src, dst, *a, **kw)
        return rename

    monkeypatch.setattr(os, "fsync", fsync)
    for name in ("replace", "rename", "link"):
        monkeypatch.setattr(os, name, renamer(name))
    return events


def _writers(tmp_path: Path):
    from clothcli.learn.cache import CacheSpec, FrameCache
    from clothcli.learn.checkpoint import save_checkpoint
    from clothcli.learn.splits import Split
    from clothcli.schema import load_schema
    from clothcli.store.labels_csv import export_labels_csv

    def labels():
        with Catalog.open(tmp_path / "data") as cat:
            cat.ensure_garment(1, source="real")
            export_labels_csv(cat, load_schema(), tmp_path / "labels.csv")

    def cache_index():
        FrameCache(tmp_path, CacheSpec.for_network("tactile", (64, 80)))._save()

    return {
        "recording": lambda: write_iteration(tmp_path / "iter_0000.h5", make_record(n_frames=3)),
        "checkpoint": lambda: save_checkpoint(tmp_path / "model.pt", {"network": "depth"}),
        "labels_csv": labels,
        "split": lambda: Split("random", 0, [1], [2], []).save(tmp_path / "split.json"),
        "cache_index": cache_index,
    }


@pytest.mark.parametrize("writer", ["recording", "checkpoint", "labels_csv", "split", "cache_index"])
def test_every_atomic_writer_uses_the_durable_protocol(tmp_path, monkeypatch, writer):
    target = {"recording": "iter_0000.h5", "checkpoint": "model.pt", "labels_csv": "labels.csv",
              "split": "split.json", "cache_index": "index.json"}[writer]
    fn = _writers(tmp_path)[writer]
    events = _durable_writes(monkeypatch)
    fn()
    renames = [e for e in events if e[0] == "rename" and target in e[1]]
    assert renames == [("rename", f".{target}.PID.partial")], events  # the name `data check` reads a pid from
    i = events.index(renames[0])
    assert ("fsync", "file") in events[:i] and ("fsync", "folder") in events[i:], events
    assert (tmp_path / target).exists()
    assert not [p for p in tmp_path.iterdir() if is_partial(p)]


def test_importer_and_collect_commit_through_the_same_function(tmp_path, monkeypatch):
    """`store_iteration` (collect, explore) and the ICRA18 importer both end in Catalog.commit_iteration."""
    calls: list[str] = []
    real = Catalog.commit_iteration

    def spy(self, rec, final, *a, **kw):
        calls.append(Path(final).name)
        return real(self, rec, final, *a, **kw)

    monkeypatch.setattr(Catalog, "commit_iteration", spy)
    cat = _new_session(tmp_path / "data")
    store_iteration(cat, make_record(session_id=SESSION, iteration_index=0, n_frames=3))
    assert calls == ["iter_0000.h5"]
    cat.close()
    from icra18_fixture import write_icra18_fixture

    from clothcli.importers.icra18.importer import Icra18Importer
    from clothcli.schema import load_schema

    source = write_icra18_fixture(tmp_path / "icra18", train_cloths=(3,), test_cloths=(12,), trials_per_cloth=2,
                                  broken=False).root
    with Catalog.open(tmp_path / "imported") as cat:
        report = Icra18Importer(cat, load_schema()).run(source)
    assert report.imported > 0 and len(calls) == 1 + report.imported


def test_a_commit_never_overwrites_a_finished_file(tmp_path):
    cat = _new_session(tmp_path / "data")
    rec = make_record(session_id=SESSION, iteration_index=0, n_frames=3)
    store_iteration(cat, rec)
    final = cat.session_dir(42, SESSION) / iteration_filename(0)
    before = final.stat().st_mtime_ns
    with pytest.raises(Exception, match="never rewritten"):
        store_iteration(cat, dataclasses.replace(rec, contact=False))
    assert final.stat().st_mtime_ns == before and len(cat.iterations()) == 1
    cat.close()
