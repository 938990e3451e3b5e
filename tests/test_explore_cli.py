"""`clothcli explore` on the simulated rig with tiny trained models: re-trials, stored trials, Table III,
policy comparison, and every bad input as one line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from clothcli.cli.app import run
from clothcli.collect.procedure import PerceptionSettings, perceive
from clothcli.learn.checkpoint import load_checkpoint
from clothcli.learn.grip_judge import gel_deposit
from clothcli.learn.infer import load_model, score_patches
from clothcli.perception.patch import crop_patch
from clothcli.rig.config import load_rig
from clothcli.rig.protocols import DepthFrame
from clothcli.store.catalog import Catalog
from clothcli.store.recording import read_iteration


@pytest.fixture
def store(explore_copy):  # conftest.py: a copy of the session's small benchmark and its models
    return explore_copy


def _explore(store, *args: str) -> list[str]:
    return ["--data", str(store.root), "explore", "--tactile-model", str(store.tactile), "--depth-model",
            str(store.depth), "--rig", str(store.rig), *args]


def _explore_json(store, capsys, *args: str) -> dict:
    capsys.readouterr()
    assert run(_explore(store, "--json", *args)) == 0
    return json.loads(capsys.readouterr().out)


def _sessions(store, kind: str = "explore") -> list[dict]:
    with Catalog.open(store.root) as catalog:
        return [s for s in catalog.sessions() if s["kind"] == kind]


def _records(store, session_id: str):
    with Catalog.open(store.root) as catalog:
        rows = sorted(catalog.iterations(session_id=session_id), key=lambda r: r.iteration_index)
        return [read_iteration(catalog.iteration_path(r)) for r in rows]


def test_unreachable_threshold_runs_every_trial_and_stores_each(store, capsys):
    doc = _explore_json(store, capsys, "--garment", "2", "--threshold", "1.0", "--max-trials", "3", "--seed", "5")
    assert doc["trials"] == 3 and doc["status"] == "finished"
    assert doc["method"] in ("fallback", "none") and doc["confident"] is False
    assert len(doc["prediction"]) == 11
    (session,) = _sessions(store)
    assert session["session_id"] == doc["session_id"] and session["status"] == "finished"
    assert session["config"]["policy"] == "depth_net" and session["config"]["threshold"] == 1.0
    recs = _records(store, doc["session_id"])
    assert [r.iteration_index for r in recs] == [0, 1, 2]
    for rec, logged in zip(recs, doc["trial_log"], strict=True):
        assert rec.attrs["policy"] == "depth_net"
        assert rec.attrs["explore_confident"] == logged["confident"] is False
        assert rec.contact == logged["contact"]
        assert rec.attrs["explore_stop_rule"] == doc["stop_on"] == "washing"  # no reviews, so no grip judge
        if logged["washing_method_probability"] is not None:
            assert rec.attrs["explore_confidence"] == pytest.approx(logged["confidence"])
            assert logged["confidence"] == pytest.approx(logged["washing_method_probability"])
            assert rec.attrs["explore_washing_probability"] == pytest.approx(logged["washing_method_probability"])
    if doc["method"] == "fallback":  # the most confident contact trial stands in
        contact = [t for t in doc["trial_log"] if t["contact"]] or doc["trial_log"]
        best = max(t["confidence"] or 0 for t in contact)
        assert doc["trial_log"][doc["decided_by_trial"] - 1]["confidence"] == best
    assert run(["--data", str(store.root), "data", "check"]) == 0


def test_low_threshold_stops_at_the_first_trial_with_contact(store, capsys):
    """With a threshold any prediction reaches, the first trial with contact decides; misses before it are
    re-tried. Three seeds, so that at least one exploration has a miss or a hit to stop at."""
    stopped_early = 0
    for seed in ("6", "7", "8"):
        doc = _explore_json(store, capsys, "--garment", "3", "--threshold", "0.01", "--max-trials", "6",
                            "--seed", seed)
        log = doc["trial_log"]
        assert not any(t["contact"] or t["confident"] for t in log[:-1])  # a trial without contact is never confident
        assert len(_records(store, doc["session_id"])) == len(log) == doc["trials"]
        if log[-1]["contact"]:
            assert log[-1]["confident"] and doc["method"] == "confident" and doc["decided_by_trial"] == len(log)
            stopped_early += len(log) < 6
        else:
            assert len(log) == 6 and doc["method"] in ("fallback", "none")
    assert stopped_early >= 1


def test_fuse_answers_with_the_product_of_the_contact_trials(store, capsys):
    doc = _explore_json(store, capsys, "--garment", "1", "--threshold", "1.0", "--max-trials", "2", "--fuse",
                        "--seed", "7")
    assert doc["fuse"] is True and doc["method"] == "fused" and doc["decided_by_trial"] is None
    assert all(0.0 < p["probability"] <= 1.0 for p in doc["prediction"])


def test_the_good_data_rule_reads_p_good(store, capsys):
    doc = _explore_json(store, capsys, "--garment", "2", "--threshold", "1.0", "--max-trials", "2", "--seed", "5",
                        "--stop-on", "good-data")
    assert doc["stop_on"] == "good-data"
    judge = load_model(store.tactile).grip_judge
    for rec, logged in zip(_records(store, doc["session_id"]), doc["trial_log"], strict=True):
        assert rec.attrs["explore_stop_rule"] == "good-data"
        if logged["confidence"] is not None:
            assert logged["confidence"] == pytest.approx(logged["p_good_data"])
            assert rec.attrs["explore_confidence"] == pytest.approx(logged["p_good_data"])
            # the gel check the judge made: the trial's background against its gel's reference (None here: this
            # tiny store has under MIN_BACKGROUNDS iterations per gel; test_learn_grip_judge checks a known gel)
            assert logged["gel_deposit"] == gel_deposit(judge, rec.background_rgb, rec.sensor_id)


def test_a_model_without_the_grip_head_stops_on_the_washing_method(store, tmp_path, capsys):
    """No P(good data) to stop on: the default is the paper's rule, and asking for good-data is one clear line."""
    paper = tmp_path / "paper"
    assert run(["--data", str(store.root), "train", "tactile", "--epochs", "1", "--workers", "0", "--batch", "8",
                "--device", "cpu", "--no-grip-head", "--out", str(paper)]) == 0
    argv = ["--data", str(store.root), "explore", "--tactile-model", str(paper), "--depth-model", str(store.depth),
            "--rig", str(store.rig), "--garment", "1", "--max-trials", "1", "--seed", "3"]
    _one_line_error(capsys, argv + ["--stop-on", "good-data"], "has no grip-quality head")
    assert _sessions(store) == []
    capsys.readouterr()
    assert run(argv + ["--json"]) == 0
    assert json.loads(capsys.readouterr().out)["stop_on"] == "washing"


def test_rich_tables_name_the_deciding_trial(store, capsys):
    assert run(_explore(store, "--garment", "2", "--threshold", "0.01", "--max-trials", "3", "--seed", "3")) == 0
    out = capsys.readouterr().out
    assert "Washing method" in out and "decided by" in out and "Depth score" in out


def test_the_gripped_candidate_is_the_depth_networks_best(store, capsys):
    """Perception re-run on the stored depth image: the stored candidate has the highest score."""
    doc = _explore_json(store, capsys, "--garment", "4", "--threshold", "1.0", "--max-trials", "2", "--seed", "8")
    depth = load_model(store.depth)
    config, settings = load_rig(store.rig), PerceptionSettings()
    for rec in _records(store, doc["session_id"]):
        frame = DepthFrame(rec.depth_image_m, rec.camera_K, rec.camera_T_cam_to_world)
        grid, cands = perceive(frame, config, settings)
        patches = [crop_patch(grid, (x, y), settings.patch_size_m, settings.patch_pixels)
                   for x, y in zip(cands.x_m, cands.y_m, strict=True)]
        scores = score_patches(depth, patches)
        assert int(rec.attrs["candidate_index"]) == int(np.argmax(scores))
        assert rec.attrs["explore_depth_score"] == pytest.approx(float(scores.max()), abs=1e-5)


def test_evaluate_writes_table_three_and_compares_policies(store, tmp_path, capsys):
    md, js = tmp_path / "t3.md", tmp_path / "t3.json"
    code = run(_explore(store, "--evaluate", "--garments", "test", "--repeats", "2", "--max-trials", "2",
                        "--fuse", "--compare-policies", "--markdown", str(md), "--json-out", str(js)))
    assert code == 0
    out = capsys.readouterr().out
    assert "Table III" in out and "Grip choice" in out
    doc = json.loads(js.read_text())
    test_garments = load_checkpoint(store.tactile)["split"]["test_garments"]
    assert doc["garments"] == sorted(test_garments) and doc["explorations"] == 2 * len(test_garments)
    log = doc["explorations_log"]
    assert doc["mean_trials"] == pytest.approx(np.mean([o["trials"] for o in log]))
    for prop in doc["properties"]:
        assert prop["without_retrial"] is not None and prop["with_retrial"] is not None
        hits = [o["correct"]["first"][prop["key"]] for o in log]
        assert prop["without_retrial"] == pytest.approx(np.mean(hits))
    comparison = doc["comparison"]
    assert comparison["grips"] == sum(o["trials"] for o in log)
    assert sum(comparison["pairs"].values()) == comparison["grips"]
    sessions = _sessions(store)
    purposes = sorted(s["config"]["purpose"] for s in sessions)
    assert purposes.count("table_iii") == purposes.count("policy_comparison") == doc["explorations"]
    random_sessions = [s for s in sessions if s["config"]["purpose"] == "policy_comparison"]
    assert all(s["config"]["policy"] == "random" for s in random_sessions)
    text = md.read_text()
    assert "| Property | Chance | Without re-trial | With re-trial |" in text and "Fused" in text
    assert run(["--data", str(store.root), "data", "check"]) == 0


def _one_line_error(capsys, argv: list[str], needle: str) -> None:
    capsys.readouterr()
    code = run(argv)
    err = capsys.readouterr().err.strip()
    assert code != 0, argv
    assert needle in err, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err


def test_bad_inputs_are_one_line(store, tmp_path, capsys):
    base = ["--data", str(store.root), "explore", "--rig", str(store.rig)]
    t, d = ["--tactile-model", str(store.tactile)], ["--depth-model", str(store.depth)]
    cases = [
        (base + ["--garment", "1", "--tactile-model", str(tmp_path / "nope.pt")] + d, "no such model"),
        (base + ["--garment", "1", "--tactile-model", str(store.depth)] + d, "is a depth (grip-success) model"),
        (base + ["--garment", "1"] + t + ["--depth-model", str(store.tactile)], "this is a tactile model"),
        (base + ["--garment", "1", "--threshold", "0"] + t + d, "--threshold"),
        (base + ["--garment", "1", "--max-trials", "0"] + t + d, "--max-trials"),
        (base + t + d, "--garment"),
        (base + ["--garment", "x1"] + t + d, "not an integer"),
        (base + ["--evaluate", "--garment", "1"] + t + d, "drop --garment"),
        (base + ["--evaluate", "--garments", "a,b"] + t + d, "--garments"),
        (base + ["--evaluate", "--garments", "99"] + t + d, "garment 99 is not in the catalog"),
        (base + ["--evaluate", "--repeats", "0"] + t + d, "--repeats"),
        (base + ["--garment", "1", "--compare-policies"] + t + d, "go with --evaluate"),
        (base + ["--garment", "1", "--stop-on", "luck"] + t + d, "--stop-on 'luck'"),
        (["--data", str(store.root), "explore", "--rig", str(tmp_path / "no.yaml"), "--garment", "1"] + t + d,
         "no such rig file"),
    ]
    not_a_model = tmp_path / "junk.pt"
    not_a_model.write_bytes(b"not a model")
    cases.append((base + ["--garment", "1", "--tactile-model", str(not_a_model)] + d, "not a clothcli model"))
    for argv, needle in cases:
        _one_line_error(capsys, argv, needle)
    assert _sessions(store) == []  # nothing started on bad input
