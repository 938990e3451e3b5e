"""Each injected fault of the simulated rig (probability 1.0 in the rig file) is handled by the procedure."""

import pytest
from collect_rigs import sim_rig_file

from clothcli.cli.app import run
from clothcli.collect.policies import RandomPolicy
from clothcli.collect.procedure import IterationContext, run_iteration
from clothcli.collect.session import collect, iteration_rng, new_plan
from clothcli.rig.config import load_rig
from clothcli.rig.registry import build_rig
from clothcli.store.catalog import Catalog
from clothcli.store.recording import read_iteration


def _iterations(tmp_path, fault: str, n: int = 1):
    """(record, world, rig) after each of n iterations on a rig with `fault` armed in every iteration."""
    rig = build_rig(load_rig(sim_rig_file(tmp_path, {fault: 1.0})), seed=4, garment_id=2, garment_seed=0)
    with rig:
        ctx = IterationContext(2, "g0002-c-test", rig.tactile.sensor_id, RandomPolicy())
        for i in range(n):
            rig.begin_iteration(i)
            rec = run_iteration(rig, i, ctx, iteration_rng(4, i))
            yield rec, rig.depth.world, rig


def _one_iteration(tmp_path, fault: str):
    return next(_iterations(tmp_path, fault))


def _assert_recovered(rig, world):
    """The gripper is open and the arm back at the safe height, as after any fault."""
    proc = rig.config.procedure
    assert world.closure is None and world.gripper_width_mm == pytest.approx(proc.open_width_mm)
    assert world.arm_pose.z_m == pytest.approx(proc.safe_height_m)


@pytest.mark.parametrize("fault, stage", [
    ("gripper_timeout", "gripper reading during closure"),
    ("gelsight_disconnect", "GelSight frame during closure"),
    ("arm_protective_stop", "arm descent"),
])
def test_a_fault_mid_iteration_opens_retracts_and_is_recorded(tmp_path, fault, stage):
    faults = 0
    for rec, world, rig in _iterations(tmp_path, fault, 4):
        _assert_recovered(rig, world)  # after a fault as after a normal iteration
        if rec.outcome != "fault":  # armed, but the closure ended before the fault's moment
            continue
        faults += 1
        assert rec.contact is False
        assert rec.fault_reason.startswith(stage) and "recovery" not in rec.fault_reason
        assert rec.frames_rgb.shape[1:] == (120, 160, 3)
        if fault == "gelsight_disconnect":
            assert rig.tactile.connected and rig.tactile.read().image_rgb.shape == (120, 160, 3)  # reopened
    assert faults >= 2


def test_dropped_gelsight_frames_are_counted_not_fatal(tmp_path):
    rec, _, _ = _one_iteration(tmp_path, "gelsight_frame_drop")
    assert rec.outcome != "fault"
    assert rec.attrs["dropped_frames"] >= 1  # seen as gaps in the frames' time stamps
    assert (rec.frame_time_s[1:] > rec.frame_time_s[:-1]).all()


def test_a_missing_depth_frame_is_read_again(tmp_path):
    rec, _, _ = _one_iteration(tmp_path, "depth_missing")
    assert rec.outcome != "fault" and rec.attrs["depth_retries"] == 1


def test_faults_are_stored_and_the_session_goes_on_then_stops_after_n_in_a_row(tmp_path, capsys):
    rig = sim_rig_file(tmp_path, {"gripper_timeout": 1.0}, procedure={"max_consecutive_faults": 3})
    code = run(["--data", str(tmp_path), "collect", "--garment", "2", "--iterations", "6", "--rig", str(rig)])
    err = capsys.readouterr().err
    assert code != 0 and "3 consecutive device faults" in err and "--resume" in err
    with Catalog.open(tmp_path, create=False) as catalog:
        rows = catalog.iterations(garment_id=2)
        outcomes = [r.outcome for r in rows]
        # armed in every iteration; it fires unless the closure ends first. After a fault the session goes
        # on, and the third fault in a row stops it
        assert outcomes[-3:] == ["fault"] * 3 and len(outcomes) < 6 and "fault" not in outcomes[:-3][-1:]
        assert catalog.sessions(2)[0]["status"] == "aborted"
        rec = read_iteration(catalog.iteration_path(rows[-1]))
        assert "gripper" in rec.fault_reason and rec.contact is False
    assert run(["--data", str(tmp_path), "data", "check"]) == 0


def test_an_occasional_fault_does_not_stop_the_session(tmp_path):
    rig = sim_rig_file(tmp_path, {"arm_protective_stop": 0.5}, procedure={"max_consecutive_faults": 6})
    with Catalog.open(tmp_path) as catalog:
        result = collect(catalog, new_plan(2, 6, rig, seed=5))
        outcomes = [r.outcome for r in catalog.iterations(garment_id=2)]
    assert result.status == "finished" and len(outcomes) == 6
    assert 0 < outcomes.count("fault") < 6
