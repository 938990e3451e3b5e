"""The simulated gripper and camera report what real ones do: offsets, ripple, quanta, jitter, dropped frames.

On the landed simulator the force reading was the force law itself (noise-free), the closure ran at exactly
the commanded speed and frames came exactly 1/fps apart, so frame count and peak force carried thickness
more tightly than any real rig allows.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_sim_world import small_rig

from clothcli.errors import RigConfigError
from clothcli.rig.protocols import Pose
from clothcli.rig.registry import build_rig
from clothcli.sim.readout import READOUT_DEFAULTS, GraspReadout, readout_spec
from clothcli.sim.world import World


def test_wsg50_force_reading_has_offset_ripple_and_its_resolution():
    spec = READOUT_DEFAULTS["wsg50"]
    readout = GraspReadout.draw(spec, 1.0, np.random.default_rng(0))
    readings = np.array([readout.force_n(10.0) for _ in range(400)])
    assert readings.std() == pytest.approx(spec.force_noise_sd_n, rel=0.2)  # ripple per reading
    assert np.allclose(readings, np.round(readings / 0.01) * 0.01)  # reported in 1/100 N
    offsets = [GraspReadout.draw(spec, 1.0, np.random.default_rng(s)).offset_n for s in range(200)]
    assert np.std(offsets) == pytest.approx(spec.force_offset_sd_n, rel=0.25)  # left after each tare
    assert readout.width_mm(5.0, 20.0) == pytest.approx(5.0 + 20.0 * spec.finger_compliance_mm_per_n, abs=0.01)


def test_robotiq_force_comes_from_current_in_coarse_steps():
    spec = readout_spec({"readout": {"model": "robotiq"}})
    readout = GraspReadout.draw(spec, 1.0, np.random.default_rng(1))
    values = {readout.force_n(13.0) for _ in range(50)}
    assert all(v % 4.0 == pytest.approx(0.0, abs=1e-9) or v % 4.0 == pytest.approx(4.0) for v in values)
    assert readout.width_mm(10.0, 0.0) % (85.0 / 227.0) == pytest.approx(0.0, abs=1e-6)


def test_rig_file_readout_fields_are_checked():
    assert readout_spec({"readout": {"model": "wsg50", "force_noise_sd_n": 0.5}}).force_noise_sd_n == 0.5
    for bad, words in (({"model": "kuka"}, "not one of"), ({"force_noise": 1}, "unknown field"),
                       ({"frame_drop": "lots"}, "expected a number"), ({"frame_drop": 1.5}, "below 1")):
        with pytest.raises(RigConfigError, match=words):
            readout_spec({"readout": bad})
    with pytest.raises(RigConfigError, match="sim.readout.model"):
        build_rig(dataclasses.replace(small_rig(), sim={"readout": {"model": "kuka"}}), garment_id=1)


def _held_grasps(readout: str | None, sessions: range) -> list[tuple[int, float]]:
    """(readings from the first touch to the stop, peak force reading) of held grasps of ONE garment over
    several sessions: the closure as the procedure reads it, without rendering the frames."""
    out = []
    for session_seed in sessions:
        world = World(small_rig(readout=readout), 12, 0, session_seed)
        for it in range(3):
            world.begin_iteration(it)
            fold = world.scene.folds[it % len(world.scene.folds)]
            x, y = fold.centre_m
            top = float(world.scene.height_at(x, y))
            world.move_arm(Pose(x, y, top - 0.012, fold.direction_rad + math.pi / 2), 0.1, 1.0)
            world.begin_closure(4.0, 20.0)
            forces = []
            for _ in range(2000):
                world.clock_s += 1.0 / world.fps
                reading = world.gripper_reading()
                forces.append(reading.force_n)
                if reading.blocked or not reading.moving:
                    break
            if world.closure.outcome.kind == "hold":
                touching = [i for i, f in enumerate(forces) if f > 0.2]
                out.append((len(forces) - touching[0], max(forces)))
            world.open_gripper(60.0, 100.0)
    return out


def test_frame_count_and_peak_force_carry_the_garment_only_loosely():
    ideal = _held_grasps("ideal", range(6))
    noisy = _held_grasps(None, range(6))
    assert len(ideal) >= 4 and len(noisy) >= 4
    assert all(f == pytest.approx(20.0) for _, f in ideal)  # the ideal readout: the force limit exactly
    peaks = np.array([f for _, f in noisy])
    assert peaks.std() > 0.1  # a real gripper's reading at the same stop varies grasp to grasp
    assert np.std([n for n, _ in noisy]) > np.std([n for n, _ in ideal])


def test_frames_come_with_timing_jitter_and_drops():
    world = World(small_rig(), 2, 0, 0)
    world.begin_iteration(0)
    times = np.array([world.tactile_frame()[1] for _ in range(600)])
    steps = np.diff(times) * world.fps
    assert np.std(steps[steps < 1.5]) > 0.02  # jitter around one period
    dropped = np.round(steps).astype(int) - 1
    assert 0.005 < dropped.sum() / len(steps) < 0.05  # a dropped frame now and then (the default: 2 %)
