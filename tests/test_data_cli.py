"""`clothcli data info / check / reindex` on a real dataset, and every kind of damage `check` must report."""

from __future__ import annotations

import sqlite3
import subprocess
import sys

import h5py
import pytest
from datasets import small_dataset, write_session

from clothcli.cli.app import run
from clothcli.schema import load_schema
from clothcli.store.catalog import CATALOG_FILENAME, Catalog
from clothcli.store.check import check_dataset
from clothcli.store.info import dataset_summary


@pytest.fixture(autouse=True)
def _wide(monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")


def _run(root, *argv):
    return run(["--data", str(root), *argv])


def _kinds(root) -> dict[str, str]:
    """{finding kind: level} of a library check."""
    with Catalog.open(root) as cat:
        return {f.kind: f.level for f in check_dataset(cat, load_schema()).findings}


def _dead_pid() -> int:
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    return int(proc.stdout)


def test_info_counts_per_garment(tmp_path, capsys):
    small_dataset(tmp_path)
    schema = load_schema()
    with Catalog.open(tmp_path) as cat:
        rows = cat.iterations(garment_id=42)
        cat.add_review(rows[0].id, "invalid")
        cat.add_review(rows[1].id, "valid")  # the automatic verdict said no contact; a person disagrees
        cat.set_labels(42, {k: 0 for k in schema.keys()}, schema)
        cat.set_labels(43, {"season": 1}, schema, kind="sim_truth")
        summary = dataset_summary(cat, schema)
    g42, g43 = summary.garments
    assert (g42.sessions, g42.iterations, g42.valid, g42.invalid, g42.unreviewed, g42.usable) == (1, 3, 1, 1, 1, 2)
    assert (g43.iterations, g43.unreviewed, g43.usable) == (2, 2, 2)
    assert g42.label_state == "complete" and g42.label_kinds == {"person": 11}
    assert g43.label_state == "partial" and g43.label_kinds == {"sim_truth": 1}
    tot = summary.total()
    assert (tot.iterations, tot.usable, tot.labelled, tot.frames) == (5, 4, 1, 5 * 12)
    assert _run(tmp_path, "data", "info") == 0
    out = capsys.readouterr().out
    assert "11/11 (person)" in out and "1/11 (sim_truth)" in out and "1 complete" in out


def test_info_without_a_catalog_is_one_line(tmp_path, capsys):
    assert _run(tmp_path / "none", "data", "info") == 1
    err = capsys.readouterr().err.strip()
    assert "no catalog" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "none").exists()


def test_check_is_clean_on_a_fresh_dataset(tmp_path, capsys):
    small_dataset(tmp_path)
    assert _run(tmp_path, "data", "check", "--deep") == 0
    assert "5 file(s), 5 index row(s): 0 error(s), 0 warning(s)" in capsys.readouterr().out


def test_missing_file_is_an_error_and_reindex_drops_its_row_keeping_reviews(tmp_path):
    paths = small_dataset(tmp_path)
    with Catalog.open(tmp_path) as cat:
        row = cat.iterations(garment_id=43)[1]
        cat.add_review(row.id, "valid")
    paths[43][1].unlink()
    assert _run(tmp_path, "data", "check") == 1
    assert _kinds(tmp_path) == {"missing": "error"}
    assert _run(tmp_path, "data", "reindex") == 0
    assert _run(tmp_path, "data", "check") == 0
    with Catalog.open(tmp_path) as cat:
        assert len(cat.iterations()) == 4 and cat.review_history(row.id)[0]["verdict"] == "valid"


@pytest.mark.parametrize("damage, detail", [
    ("truncate", "not a readable HDF5 file"),
    ("version", "format version 7 is not supported"),
    ("junk", "not a readable HDF5 file"),
])
def test_unreadable_files_are_errors_naming_why(tmp_path, capsys, damage, detail):
    paths = small_dataset(tmp_path)
    target = paths[42][2]
    if damage == "truncate":
        target.write_bytes(target.read_bytes()[:3000])
    elif damage == "version":
        with h5py.File(target, "r+") as h5:
            h5.attrs["format_version"] = 7
    else:
        target.write_bytes(b"\x89HDF\r\n" + b"\x00" * 400)
    assert _run(tmp_path, "data", "check") == 1
    out = capsys.readouterr().out
    assert "unreadable" in out and detail in out and "iter_0002.h5" in out
    assert _run(tmp_path, "data", "reindex") == 1  # cannot index what it cannot read; says so
    assert "not indexed" in capsys.readouterr().out
    with Catalog.open(tmp_path) as cat:  # the row of a damaged file is not dropped
        assert len(cat.iterations()) == 5


def test_orphaned_file_is_an_error_that_fix_indexes(tmp_path, capsys):
    small_dataset(tmp_path)
    with Catalog.open(tmp_path) as cat:
        write_session(cat, 44, 2, session_id="g0044-c-orphan")
        cat.conn.execute("DELETE FROM iterations WHERE session_id = 'g0044-c-orphan'")
    assert _run(tmp_path, "data", "check") == 1
    assert _kinds(tmp_path) == {"orphaned": "error"}
    capsys.readouterr()
    assert _run(tmp_path, "data", "check", "--fix") == 0
    assert "indexed 2 orphaned file(s)" in capsys.readouterr().out
    assert _run(tmp_path, "data", "check") == 0


def test_inconsistent_row_is_an_error_and_reindex_corrects_it_in_place(tmp_path):
    small_dataset(tmp_path)
    with Catalog.open(tmp_path) as cat:
        row = cat.iterations(garment_id=42)[0]
        cat.add_review(row.id, "invalid")
        cat.conn.execute("UPDATE iterations SET contact = 0, n_frames = 99 WHERE id = ?", (row.id,))
    with Catalog.open(tmp_path) as cat:
        [finding] = check_dataset(cat).findings
    assert finding.kind == "inconsistent"
    assert "contact: row=False file=True" in finding.detail and "n_frames: row=99 file=12" in finding.detail
    assert _run(tmp_path, "data", "check") == 1
    assert _run(tmp_path, "data", "reindex") == 0
    assert _run(tmp_path, "data", "check") == 0
    with Catalog.open(tmp_path) as cat:
        fixed = cat.iterations(garment_id=42)[0]
    assert fixed.id == row.id and fixed.contact and fixed.n_frames == 12 and fixed.review_state == "invalid"


def test_stray_temp_file_is_a_warning_fix_removes_and_a_live_writer_is_left_alone(tmp_path, capsys):
    paths = small_dataset(tmp_path)
    folder = paths[42][0].parent
    stray = folder / f".iter_0003.h5.{_dead_pid()}.partial"
    stray.write_bytes(b"half an iteration")
    live = folder / f".iter_0004.h5.{__import__('os').getpid()}.partial"
    live.write_bytes(b"being written")
    assert _run(tmp_path, "data", "check") == 0
    out = capsys.readouterr().out
    assert "stray_temp" in out and "in_progress" in out and "1 warning(s)" in out
    assert _run(tmp_path, "data", "check", "--fix") == 0
    assert not stray.exists() and live.exists()
    assert all(p.exists() for ps in paths.values() for p in ps)


def test_labels_under_another_schema_are_a_warning(tmp_path):
    small_dataset(tmp_path)
    with Catalog.open(tmp_path) as cat:
        cat.conn.execute("INSERT INTO labels(garment_id, property, class_index, class_key, kind, author, "
                         "schema_version, schema_hash, created_at) VALUES (42, 'thickness', 1, 'thin', 'person', "
                         "'x', 1, 'oldhash', 'then')")
    assert _kinds(tmp_path) == {"labels": "warning"}
    assert _run(tmp_path, "data", "check") == 0


def test_reindex_rebuilds_a_lost_catalog_from_the_files(tmp_path, capsys):
    small_dataset(tmp_path)
    with Catalog.open(tmp_path) as cat:
        before = [(r.path, r.contact, r.n_frames, r.sensor_id, r.started_at) for r in cat.iterations()]
    for p in tmp_path.glob(CATALOG_FILENAME + "*"):
        p.unlink()
    assert _run(tmp_path, "data", "reindex") == 0
    out = capsys.readouterr().out
    assert "rows added" in out and "sessions created" in out
    with Catalog.open(tmp_path) as cat:
        after = [(r.path, r.contact, r.n_frames, r.sensor_id, r.started_at) for r in cat.iterations()]
        assert sorted(after) == sorted(before)
        assert [g["source"] for g in cat.garments()] == ["real", "real"]  # make_record's rig is 'test'
        session = cat.session("g0042-c-test")
        assert session["kind"] == "collect" and session["status"] == "finished"
        assert session["config"] == {"inferred_from_files": True}
    assert _run(tmp_path, "data", "check") == 0
    assert _run(tmp_path, "data", "reindex") == 0  # idempotent
    assert "rows added" in capsys.readouterr().out


def test_two_files_claiming_one_iteration_are_reported(tmp_path, capsys):
    paths = small_dataset(tmp_path)
    twin = paths[42][0].with_name("iter_0007.h5")
    twin.write_bytes(paths[42][0].read_bytes())
    assert _run(tmp_path, "data", "check") == 1
    assert _run(tmp_path, "data", "reindex") == 1
    assert "already indexed for another file" in capsys.readouterr().out


def test_corrupt_catalog_is_one_line(tmp_path, capsys):
    small_dataset(tmp_path)
    (tmp_path / CATALOG_FILENAME).write_bytes(b"garbage" * 1000)
    for p in tmp_path.glob(CATALOG_FILENAME + "-*"):
        p.unlink()
    for cmd in ("info", "check", "reindex"):
        assert _run(tmp_path, "data", cmd) == 1
        err = capsys.readouterr().err.strip()
        assert "not a readable catalog" in err and len(err.splitlines()) == 1


def test_check_survives_a_locked_reader(tmp_path):
    """A second process holding a read transaction (WAL) does not stop check or reindex."""
    small_dataset(tmp_path)
    other = sqlite3.connect(tmp_path / CATALOG_FILENAME)
    other.execute("BEGIN")
    other.execute("SELECT COUNT(*) FROM iterations").fetchone()
    try:
        assert _run(tmp_path, "data", "check") == 0
        assert _run(tmp_path, "data", "reindex") == 0
    finally:
        other.close()
