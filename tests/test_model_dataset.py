"""A model knows the dataset it was trained on (issue 18, items 4 and 11): eval and explore against another
store refuse in one line unless `--data` names it and its garments are there; a run that measures nothing
exits 1."""

from __future__ import annotations

import json

import pytest
from learn_store import make_learn_store

from clothcli.cli.app import run
from clothcli.learn.checkpoint import load_checkpoint
from clothcli.store.catalog import Catalog


@pytest.fixture
def built(explore_built):
    return explore_built


@pytest.fixture(scope="module")
def other(tmp_path_factory):
    """Another dataset holding garments with the same ids (0..4) as the models' (1..4)."""
    return make_learn_store(tmp_path_factory.mktemp("other") / "clothdata", n_garments=5, iterations=3)


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def _explore(store, *args: str) -> list[str]:
    return ["explore", "--tactile-model", str(store.tactile), "--depth-model", str(store.depth), "--rig",
            str(store.rig), "--max-trials", "1", *args]


def test_a_model_records_its_datasets_catalog_id(built):
    with Catalog.open(built.root) as catalog:
        assert catalog.catalog_id and len(catalog.catalog_id) == 16
        for model in (built.tactile, built.depth):
            assert load_checkpoint(model)["dataset_id"] == catalog.catalog_id
    with Catalog.open(built.root) as catalog:  # stable: the same id every time the store is opened
        assert load_checkpoint(built.tactile)["dataset_id"] == catalog.catalog_id


def test_eval_on_another_store_by_default_is_refused_in_one_line(built, other, capsys, monkeypatch):
    monkeypatch.chdir(other.parent)  # ./clothdata is the other store, named by nobody
    monkeypatch.delenv("CLOTHCLI_DATA", raising=False)
    for argv in (["eval", str(built.tactile), "--workers", "0"], _explore(built, "--garment", "1")):
        assert run(argv) == 1
        err = _one_line(capsys)
        assert "was trained on" in err and str(built.root) in err and "pass --data" in err


def test_eval_on_a_store_named_with_data_needs_the_models_garments(built, other, tmp_path, capsys):
    lacking = make_learn_store(tmp_path / "lacking", n_garments=2, iterations=2)  # garments 0 and 1 only
    assert run(["--data", str(lacking), "eval", str(built.tactile), "--workers", "0"]) == 1
    err = _one_line(capsys)
    assert "lacks its garments" in err and "2, 3, 4" in err
    assert run(["--data", str(lacking), *_explore(built, "--garment", "3")]) == 1
    assert "lacks its garments 3" in _one_line(capsys)
    with Catalog.open(lacking) as catalog:
        assert catalog.sessions(kind="explore") == []  # refused before anything was explored
    out = tmp_path / "t2.json"
    assert run(["--data", str(other), "eval", str(built.tactile), "--workers", "0", "--json", str(out)]) == 0
    err = capsys.readouterr().err
    assert "warning:" in err and "measuring it on another dataset" in err
    assert json.loads(out.read_text())[0]["dataset_note"].startswith(str(built.tactile))


def test_an_evaluation_that_measures_nothing_exits_1(built, tmp_path, capsys):
    store = built.copy(tmp_path)
    with Catalog.open(store.root) as catalog:  # the same dataset, its iterations gone from the index
        catalog.conn.execute("DELETE FROM iterations")
    for model in (store.tactile, store.depth):
        assert run(["--data", str(store.root), "eval", str(model), "--workers", "0"]) == 1
        err = _one_line(capsys)
        assert "nothing to measure" in err and "0 seen / 0 unseen" in err
