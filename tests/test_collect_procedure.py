"""The gripping iteration on the simulated rig: safety of its targets, the pluggable policy, the frames."""

import numpy as np
import pytest
from collect_rigs import sim_rig_file

from clothcli.collect.policies import RandomPolicy, policy_by_name
from clothcli.collect.procedure import IterationContext, choose_target, run_iteration
from clothcli.collect.session import iteration_rng
from clothcli.perception.candidates import Candidates
from clothcli.perception.world_frame import WorldGrid
from clothcli.rig.config import load_rig
from clothcli.rig.registry import build_rig


def _candidates(xs, ys, zs):
    n = len(xs)
    z = np.zeros(n)
    return Candidates(np.asarray(xs, float), np.asarray(ys, float), np.asarray(zs, float), z, z, np.ones(n),
                      np.zeros(n, np.int64))


class FirstPolicy:
    """Always the first candidate offered: shows which ones the procedure still offers."""

    name = "first"

    def __init__(self):
        self.offered = []

    def choose(self, candidates, grid, rng):
        self.offered.append(len(candidates))
        return 0


def test_a_candidate_the_safety_gate_would_refuse_is_skipped(tmp_path):
    config = load_rig()
    grid = WorldGrid(np.zeros((4, 4), np.float32), (0.0, 0.0), 2.5)
    cands = _candidates([0.39, 0.9, 0.1], [0.0, 0.0, 0.1], [0.02, 0.02, 0.5])  # edge ok, outside, too high
    policy = FirstPolicy()
    target = choose_target(config, cands, grid, policy, np.random.default_rng(0))
    assert target.index == 0 and policy.offered == [3]
    rest = choose_target(config, cands.take(np.array([1, 2])), grid, FirstPolicy(), np.random.default_rng(0))
    assert rest is None  # x outside the box; the other needs a grip pose above the workspace's top


def _run(tmp_path, n=2, policy=None, **rig_changes):
    rig = build_rig(load_rig(sim_rig_file(tmp_path, **rig_changes)), seed=8, garment_id=4, garment_seed=0)
    with rig:
        ctx = IterationContext(4, "g0004-c-test", rig.tactile.sensor_id, policy or RandomPolicy())
        recs = []
        for i in range(n):
            rig.begin_iteration(i)
            recs.append(run_iteration(rig, i, ctx, iteration_rng(8, i)))
        return recs, rig


def test_grip_points_stay_inside_a_small_workspace(tmp_path):
    recs, rig = _run(tmp_path, n=3, workspace={"x_m": [-0.06, 0.06], "y_m": [-0.05, 0.05]})
    assert any(rec.outcome != "fault" for rec in recs)  # some wrinkle lies inside; the others are skipped
    for rec in recs:
        if rec.outcome == "fault":
            assert "no reachable wrinkle candidate" in rec.fault_reason
            continue
        x, y, _ = rec.grip_point_m
        assert -0.04 <= x <= 0.04 and -0.03 <= y <= 0.03  # the box minus the 2 cm reach margin
        assert (np.abs(rec.candidates_m[:, 0]) <= 0.04).all()


def test_the_descent_never_goes_below_the_minimum_tcp_height(tmp_path):
    recs, rig = _run(tmp_path, n=1, procedure={"descent_below_top_m": 0.3, "min_tcp_height_m": 0.006})
    assert recs[0].descent_z_m == pytest.approx(0.006)


def test_a_plugged_in_policy_chooses_and_is_recorded(tmp_path):
    policy = FirstPolicy()
    recs, _ = _run(tmp_path, n=2, policy=policy)
    assert len(policy.offered) == 2 and all(n >= 1 for n in policy.offered)
    for rec in recs:
        assert rec.attrs["policy"] == "first" and rec.attrs["candidate_index"] == 0
        np.testing.assert_allclose(rec.grip_point_m, rec.candidates_m[0], atol=1e-6)  # strongest first


def test_frames_are_kept_from_just_before_contact_with_width_and_force(tmp_path):
    recs, rig = _run(tmp_path, n=4)
    proc = rig.config.procedure
    contact = [r for r in recs if r.contact]
    assert contact
    for rec in contact:
        assert 10 <= rec.n_frames <= proc.max_frames
        assert (np.diff(rec.frame_time_s) > 0).all()
        assert (np.diff(rec.gripper_width_mm) <= 1e-6).all()  # closing, never opening
        assert rec.gripper_force_n[0] <= 0.2 < rec.gripper_force_n.max() <= proc.grip_force_threshold_n
        assert rec.attrs["closure_frames"] >= rec.n_frames


def test_unknown_policy_name_is_refused():
    with pytest.raises(Exception, match="unknown grip policy"):
        policy_by_name("cnn")
