"""`clothcli collect` on the simulated rig: files, catalog rows, sim ground truth, resume, bad input."""

import re

import numpy as np
import pytest
from collect_rigs import sim_rig_file

from clothcli.cli.app import run
from clothcli.collect.session import StopRequest, collect, new_plan
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog
from clothcli.store.recording import read_iteration


def test_collect_five_iterations_on_a_fresh_setup(tmp_path, capsys):
    """The must-show: the default rig (640x480 GelSight), five readable files with patch and verdict."""
    assert run(["--data", str(tmp_path), "collect", "--garment", "42", "--iterations", "5", "--seed", "3"]) == 0
    with Catalog.open(tmp_path, create=False) as catalog:
        rows = catalog.iterations(garment_id=42)
        assert [r.iteration_index for r in rows] == [0, 1, 2, 3, 4]
        garment = catalog.garment(42)
        assert garment["source"] == "sim" and garment["sim_seed"] == 0
        assert catalog.label_kinds(42) == {"sim_truth"}
        assert len(catalog.labels(42, load_schema())) == 11
        session = catalog.sessions(42)[0]
        assert session["status"] == "finished" and session["seed"] == 3
        for row in rows:
            rec = read_iteration(catalog.iteration_path(row))
            assert rec.frames_rgb.shape[1:] == (480, 640, 3)
            assert rec.depth_patch_m.shape == (64, 64) and np.isfinite(rec.depth_patch_m).mean() > 0.8
            assert rec.depth_patch_size_m == pytest.approx(0.11)
            assert rec.contact == row.contact and rec.outcome == row.outcome
            assert rec.outcome in ("contact", "no_contact", "slipped")
            if rec.contact:
                assert 10 <= rec.n_frames <= 25
            assert np.isfinite(rec.grip_point_m).all() and -np.pi / 2 <= rec.gripper_yaw_rad < np.pi / 2
            assert rec.candidates_m is not None and len(rec.candidates_m) >= 1
    assert sum(r.contact for r in rows) >= 1
    assert run(["--data", str(tmp_path), "data", "check"]) == 0
    capsys.readouterr()
    assert run(["--data", str(tmp_path), "data", "info"]) == 0
    out = capsys.readouterr().out
    # garment 42: simulated, 1 session, 5 iterations, then valid / invalid / unreviewed / usable
    usable = sum(r.contact for r in rows)
    assert re.search(rf"^\s*42\s+sim\s+1\s+5\s+0\s+0\s+5\s+{usable}\s", out, re.M), out


def test_stop_request_then_resume_gives_the_uninterrupted_session(tmp_path):
    rig = sim_rig_file(tmp_path)
    stop = StopRequest()

    def stop_after_two(kind, payload):
        if kind == "iteration" and payload["index"] == 1:
            stop.request()

    with Catalog.open(tmp_path / "a") as catalog:
        plan = new_plan(7, 4, rig, seed=11)
        first = collect(catalog, plan, stop=stop, on_event=stop_after_two)
        assert first.status == "interrupted" and first.counts.done == 2
        assert catalog.session(plan.session_id)["status"] == "interrupted"
        assert run(["--data", str(tmp_path / "a"), "collect", "--garment", "7", "--resume", plan.session_id]) == 0
        resumed = [read_iteration(catalog.iteration_path(r)) for r in catalog.iterations(session_id=plan.session_id)]
        assert catalog.session(plan.session_id)["status"] == "finished"
    with Catalog.open(tmp_path / "b") as catalog:
        plan_b = new_plan(7, 4, rig, seed=11)
        collect(catalog, plan_b)
        straight = [read_iteration(catalog.iteration_path(r)) for r in catalog.iterations(session_id=plan_b.session_id)]
    assert [r.iteration_index for r in resumed] == [0, 1, 2, 3]
    for a, b in zip(resumed, straight, strict=True):
        np.testing.assert_array_equal(a.grip_point_m, b.grip_point_m)
        np.testing.assert_array_equal(a.frames_rgb, b.frames_rgb)
        assert a.outcome == b.outcome and a.sensor_id == b.sensor_id


@pytest.mark.parametrize("argv, message", [
    (["collect", "--garment", "forty-two"], "not an integer"),
    (["collect", "--garment", "-3"], "negative"),
    (["collect", "--garment", "4", "--iterations", "0"], "at least 1"),
    (["collect", "--garment", "4", "--resume", "g0004-c-nope"], "no session"),
    (["collect", "--garment", "4", "--policy", "best"], "unknown grip policy"),
    (["collect", "--garment", "4", "--rig", "/nonexistent/rig.yaml"], "cannot read rig file"),
])
def test_bad_input_is_one_line(tmp_path, capsys, argv, message):
    code = run(["--data", str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert code != 0 and message in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_resume_refuses_another_garment_and_real_garments_on_the_sim_rig(tmp_path, capsys):
    rig = sim_rig_file(tmp_path)
    with Catalog.open(tmp_path) as catalog:
        plan = new_plan(5, 1, rig, seed=1)
        collect(catalog, plan)
        catalog.ensure_garment(9, source="real")
    assert run(["--data", str(tmp_path), "collect", "--garment", "6", "--resume", plan.session_id]) != 0
    assert "garment 5, not garment 6" in capsys.readouterr().err
    assert run(["--data", str(tmp_path), "collect", "--garment", "9", "--rig", str(rig)]) != 0
    assert "real garment" in capsys.readouterr().err


def test_a_persons_labels_are_kept_when_the_simulator_adds_its_truth(tmp_path):
    schema = load_schema()
    with Catalog.open(tmp_path) as catalog:
        catalog.ensure_garment(3, source="sim", sim_seed=0)
        catalog.set_labels(3, {"thickness": 0}, schema, kind="person", author="ann")
        collect(catalog, new_plan(3, 1, sim_rig_file(tmp_path), seed=2))
        assert catalog.label_kinds(3) == {"person", "sim_truth"}
        assert catalog.label_rows(3, schema)["thickness"]["kind"] == "person"
