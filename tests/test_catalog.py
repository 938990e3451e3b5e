"""The SQLite catalog: versions, label precedence and history, the index, reviews, and refused catalogs."""

from __future__ import annotations

import sqlite3

import pytest
from datasets import write_session
from factories import make_record

from clothcli.cli.app import run
from clothcli.errors import CatalogError, LabelError
from clothcli.schema import load_schema, parse_schema
from clothcli.store.catalog import CATALOG_FILENAME, CATALOG_VERSION, Catalog


def test_open_creates_a_wal_catalog_with_its_version(tmp_path):
    with Catalog.open(tmp_path) as cat:
        assert cat.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert cat.conn.execute("SELECT value FROM meta WHERE key='catalog_version'").fetchone()[0] == str(
            CATALOG_VERSION)


def test_missing_catalog_is_refused_without_create(tmp_path):
    with pytest.raises(CatalogError, match="no catalog"):
        Catalog.open(tmp_path / "none", create=False)
    assert not (tmp_path / "none").exists()


def test_newer_catalog_is_refused_and_left_as_it_was(tmp_path):
    Catalog.open(tmp_path).close()
    conn = sqlite3.connect(tmp_path / CATALOG_FILENAME)
    conn.execute("UPDATE meta SET value = '99' WHERE key = 'catalog_version'")
    conn.commit()
    conn.close()
    with pytest.raises(CatalogError, match="catalog version 99 was written by a newer clothcli"):
        Catalog.open(tmp_path)
    conn = sqlite3.connect(tmp_path / CATALOG_FILENAME)
    assert conn.execute("SELECT value FROM meta").fetchone()[0] == "99"


def test_a_file_that_is_not_sqlite_is_refused(tmp_path):
    (tmp_path / CATALOG_FILENAME).write_bytes(b"this is not a database" * 100)
    with pytest.raises(CatalogError, match="not a readable catalog"):
        Catalog.open(tmp_path)


@pytest.mark.parametrize("setup, message", [
    ("newer", "newer clothcli"),
    ("garbage", "not a readable catalog"),
])
def test_cli_on_a_refused_catalog_is_one_line(tmp_path, capsys, setup, message):
    if setup == "newer":
        Catalog.open(tmp_path).close()
        conn = sqlite3.connect(tmp_path / CATALOG_FILENAME)
        conn.execute("UPDATE meta SET value = '2' WHERE key = 'catalog_version'")
        conn.commit()
        conn.close()
    else:
        (tmp_path / CATALOG_FILENAME).write_bytes(b"\x00junk" * 500)
    for argv in (["data", "info"], ["label", "--show"], ["label", "42", "thickness=1"], ["data", "check"]):
        assert run(["--data", str(tmp_path), *argv]) == 1
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_label_precedence_history_and_schema_hash(tmp_path):
    schema = load_schema()
    with Catalog.open(tmp_path) as cat:
        cat.set_labels(7, {"thickness": 1, "season": 3}, schema, kind="sim_truth", author="sim")
        cat.set_labels(7, {"thickness": 4}, schema, kind="imported", author="csv")
        assert cat.labels(7, schema) == {"thickness": 4, "season": 3}
        cat.set_labels(7, {"thickness": 2}, schema, kind="person", author="ann")
        cat.set_labels(7, {"thickness": 0}, schema, kind="imported", author="csv")  # a person's label still wins
        assert cat.labels(7, schema) == {"thickness": 2, "season": 3}
        assert cat.label_rows(7, schema)["thickness"]["author"] == "ann"
        assert cat.labels(7, schema, kinds=("sim_truth",)) == {"thickness": 1, "season": 3}
        assert [r["class_index"] for r in cat.label_history(7) if r["property"] == "thickness"] == [1, 4, 2, 0]
        assert cat.label_kinds(7) == {"sim_truth", "imported", "person"}
        other = parse_schema({"version": 1, "properties": [
            {"key": "thickness", "kind": "binary", "classes": [{"key": "a", "name": "a"}, {"key": "b", "name": "b"}]}]})
        assert cat.labels(7, other) == {}  # indices made under another schema mean something else
        assert cat.garment(7)["source"] == "real"


def test_labelling_many_garments_is_all_or_nothing(tmp_path):
    schema = load_schema()
    with Catalog.open(tmp_path) as cat:
        with pytest.raises(LabelError):
            cat.set_labels_many({1: {"thickness": 1}, 2: {"no_such_property": 0}}, schema)
        assert cat.label_history(1) == [] and cat.garments() == []
        with pytest.raises(CatalogError, match="label kind"):
            cat.set_labels_many({1: {"thickness": 1}}, schema, kind="guess")
        cat.set_labels_many({1: {"thickness": 1}, 2: {"season": 0}}, schema, kind="imported")
        assert cat.labels(1, schema) == {"thickness": 1} and cat.labels(2, schema) == {"season": 0}


def test_index_reviews_and_effective_valid(tmp_path):
    with Catalog.open(tmp_path) as cat:
        paths = write_session(cat, 42, 3, no_contact=(1,))
        rows = cat.iterations(garment_id=42)
        assert [r.contact for r in rows] == [True, False, True]
        assert [r.review_state for r in rows] == ["unreviewed"] * 3
        cat.add_review(rows[0].id, "invalid")
        cat.add_review(rows[1].id, "valid")
        cat.add_review(rows[1].id, "invalid", note="changed my mind")
        rows = cat.iterations(garment_id=42)
        assert [r.review_state for r in rows] == ["invalid", "invalid", "unreviewed"]
        assert [r.effective_valid for r in rows] == [False, False, True]
        assert [h["verdict"] for h in cat.review_history(rows[1].id)] == ["valid", "invalid"]
        assert cat.iteration(f"{rows[2].session_id}/2").path == rows[2].path
        assert cat.iteration(str(paths[2])).id == rows[2].id
        with pytest.raises(CatalogError, match="verdict"):
            cat.add_review(rows[0].id, "maybe")


def test_add_iteration_is_idempotent_and_refuses_a_second_file_for_one_slot(tmp_path):
    with Catalog.open(tmp_path) as cat:
        [path] = write_session(cat, 42, 1)
        rec = make_record(session_id="g0042-c-test", iteration_index=0)
        first = cat.iterations()[0].id
        assert cat.add_iteration(rec, path) == first
        twin = path.with_name("iter_0009.h5")
        twin.write_bytes(path.read_bytes())
        with pytest.raises(CatalogError, match="already indexed"):
            cat.add_iteration(rec, twin)


def test_dropping_an_index_row_keeps_its_reviews_and_never_reuses_its_id(tmp_path):
    with Catalog.open(tmp_path) as cat:
        write_session(cat, 42, 2)
        row = cat.iterations()[0]
        cat.add_review(row.id, "valid")
        cat.remove_iteration_index(row.id)
        assert [r.id for r in cat.iterations()] == [row.id + 1]
        assert [h["verdict"] for h in cat.review_history(row.id)] == ["valid"]
        assert cat.conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
        rec = make_record(session_id="g0042-c-test", iteration_index=0)
        assert cat.add_iteration(rec, tmp_path / row.path) > row.id + 1


def test_correcting_a_row_keeps_its_id(tmp_path):
    with Catalog.open(tmp_path) as cat:
        write_session(cat, 42, 1)
        row = cat.iterations()[0]
        rec = make_record(session_id="g0042-c-test", iteration_index=0, contact=False)
        cat.update_iteration_index(row.id, rec, n_frames=5)
        fixed = cat.iterations()[0]
        assert fixed.id == row.id and fixed.contact is False and fixed.n_frames == 5
