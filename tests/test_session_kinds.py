"""Session kinds are first-class (issue 18, items 3 and 9): exploring does not change what `eval` measures
or what `train` learns from (unless `--include explore`), and `data sessions` / `data iterations` list the
sessions and iterations with ids that `show` and `review` take."""

from __future__ import annotations

import json

import pytest

from clothcli.cli.app import run
from clothcli.learn.checkpoint import load_checkpoint
from clothcli.learn.datasets import collect_samples
from clothcli.learn.train import TrainConfig, split_for
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog


@pytest.fixture
def store(explore_copy):
    return explore_copy


def _eval(store, capsys, *extra: str) -> list[dict]:
    out = store.root.parent / "eval.json"
    capsys.readouterr()
    assert run(["--data", str(store.root), "eval", str(store.tactile), str(store.depth), "--workers", "0",
                "--json", str(out), *extra]) == 0
    return json.loads(out.read_text())


def _explore_test_garment(store) -> tuple[int, str]:
    gid = load_checkpoint(store.tactile)["split"]["test_garments"][0]
    assert run(["--data", str(store.root), "explore", "--garment", str(gid), "--tactile-model", str(store.tactile),
                "--depth-model", str(store.depth), "--rig", str(store.rig), "--threshold", "1.0", "--max-trials", "3",
                "--seed", "11"]) == 0
    with Catalog.open(store.root) as catalog:
        (session,) = catalog.sessions(gid, kind="explore")
    return gid, session["session_id"]


def test_exploring_does_not_change_what_eval_measures(store, capsys):
    before = _eval(store, capsys)
    gid, session_id = _explore_test_garment(store)
    after = _eval(store, capsys)
    for b, a in zip(before, after, strict=True):
        assert a["counts"] == b["counts"]
        assert a["mean_accuracy_unseen"] == b["mean_accuracy_unseen"] and a["scores"] == b["scores"]
        assert a["kinds"] == ["collect", "import"]
    with Catalog.open(store.root) as catalog:
        trials = catalog.iterations(session_id=session_id)
    included = _eval(store, capsys, "--include", "explore")
    tactile, depth = included
    assert tactile["kinds"] == depth["kinds"] == ["collect", "import", "explore"]
    assert depth["counts"]["test"] == before[1]["counts"]["test"] + len(trials)  # every trial is a depth sample
    assert tactile["counts"]["test"] == before[0]["counts"]["test"] + sum(t.effective_valid for t in trials)


def test_training_learns_from_collect_and_import_sessions_only_unless_included(store):
    from clothcli.learn.options import learning_kinds

    schema = load_schema()
    with Catalog.open(store.root) as catalog:
        samples = collect_samples(catalog, schema, "depth")
        split = split_for(catalog, schema, TrainConfig("depth"))
    _explore_test_garment(store)
    with Catalog.open(store.root) as catalog:
        assert collect_samples(catalog, schema, "depth") == samples
        assert split_for(catalog, schema, TrainConfig("depth")) == split
        with_explore = collect_samples(catalog, schema, "depth", learning_kinds(["explore"]))
        explore_rows = catalog.iterations(kinds=("explore",))
    assert len(with_explore) == len(samples) + len(explore_rows) > len(samples)
    assert run(["--data", str(store.root), "train", "depth", "--include", "collect"]) == 1  # only explore is extra


def test_sessions_and_iterations_are_listed_with_ids_show_and_review_take(store, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "250")
    gid, explore_id = _explore_test_garment(store)
    capsys.readouterr()
    assert run(["--data", str(store.root), "data", "sessions"]) == 0
    out = capsys.readouterr().out
    with Catalog.open(store.root) as catalog:
        sessions = catalog.sessions()
    assert len(sessions) == 5 and all(s["session_id"] in out for s in sessions)
    assert out.count(" collect ") == 4 and out.count(" explore ") == 1
    assert run(["--data", str(store.root), "data", "sessions", "--kind", "explore"]) == 0
    out = capsys.readouterr().out
    assert explore_id in out and " collect " not in out
    assert run(["--data", str(store.root), "data", "sessions", "--garment", str(gid), "--kind", "collect"]) == 0
    out = capsys.readouterr().out
    assert explore_id not in out and f"g{gid:04d}-c-" in out and "1 session(s)" in out
    assert run(["--data", str(store.root), "data", "iterations", explore_id]) == 0
    out = capsys.readouterr().out
    with Catalog.open(store.root) as catalog:
        rows = catalog.iterations(session_id=explore_id)
    listed = [line.split()[:2] for line in out.splitlines() if line.split()[1:2] and "/" in line.split()[1]]
    assert listed == [[str(r.id), r.ref] for r in rows]
    sheet = store.root.parent / "sheet.png"
    assert run(["--data", str(store.root), "show", listed[0][0], "--out", str(sheet), "--no-images"]) == 0
    assert sheet.is_file()
    assert run(["--data", str(store.root), "review", "--set", "invalid", listed[-1][0], listed[0][1]]) == 0
    with Catalog.open(store.root) as catalog:
        verdicts = {catalog.iteration(r.id).review_verdict for r in (rows[0], rows[-1])}
    assert verdicts == {"invalid"}
    capsys.readouterr()
    assert run(["--data", str(store.root), "data", "info"]) == 0
    info = capsys.readouterr().out
    row = next(line.split() for line in info.splitlines() if line.split()[:1] == [str(gid)])
    # garment source sess(by kind: c1 e1) iters valid invalid unrev usable explore labels
    assert row[2:5] == ["2", "(c1", "e1)"] and row[10] == str(len(rows))
    for bad in (["data", "sessions", "--kind", "bogus"], ["data", "iterations", "nope"],
                ["data", "sessions", "--garment", "x"]):
        assert run(["--data", str(store.root), *bad]) == 1
        assert len(capsys.readouterr().err.strip().splitlines()) == 1
