"""The simulated rig through its registered devices: protocols, closure physics, determinism, faults."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from clothcli.errors import DeviceError, RigConfigError
from clothcli.perception.contact import judge_contact
from clothcli.rig.config import load_rig
from clothcli.rig.protocols import Arm, DepthCamera, Gripper, Pose, TactileSensor
from clothcli.rig.registry import build_rig
from clothcli.schema import load_schema
from clothcli.sim.garments import generate_garment
from clothcli.sim.oracle import oracle_grasp
from clothcli.sim.world import World


def small_rig(faults: dict | None = None, width: int = 160, height: int = 120, readout: str | None = None):
    """The default rig at a small GelSight size; `readout='ideal'` reports the true width/force and frame times."""
    cfg = load_rig()
    devices = dict(cfg.devices)
    tactile = devices["tactile"]
    devices["tactile"] = dataclasses.replace(tactile, params={**tactile.params, "width": width, "height": height})
    sim = {**cfg.sim, "faults": {**cfg.sim.get("faults", {}), **(faults or {})}}
    if readout:
        sim["readout"] = {"model": readout}
    return dataclasses.replace(cfg, devices=devices, sim=sim)


def test_garments_are_deterministic_and_labelled_by_the_schema():
    schema = load_schema()
    g1, g2 = generate_garment(0, 42), generate_garment(0, 42)
    assert g1 == g2
    assert set(g1.labels) == set(schema.keys())
    for key, index in g1.labels.items():
        assert 0 <= index < schema.get(key).n_classes
    textiles = [generate_garment(0, i).textile for i in range(153)]
    counts = {t: textiles.count(t) for t in set(textiles)}
    assert len(counts) == 20 and min(counts.values()) >= 3  # several garments share each type
    assert generate_garment(1, 42) != g1


def test_textile_drives_the_other_labels_through_physics():
    schema = load_schema()
    thick = schema.get("thickness")
    for i in range(153):
        g = generate_garment(0, i)
        if g.textile == "parka":
            assert thick.classes[g.labels["thickness"]].key in ("extra_thick", "very_thick")
            assert g.thickness_mm > 1.4
        if g.textile == "satin":
            assert g.texture.amplitude_mm < 0.01 and g.texture.family == "satin"


def test_devices_implement_the_protocols_and_share_one_world():
    rig = build_rig(small_rig(), seed=3, garment_id=7)
    assert isinstance(rig.arm._driver, Arm) and isinstance(rig.gripper._driver, Gripper)
    assert isinstance(rig.tactile, TactileSensor) and isinstance(rig.depth, DepthCamera)
    world = rig.context.shared["world"]
    devices = (rig.arm._driver, rig.gripper._driver, rig.tactile, rig.depth)
    assert all(getattr(d, "world", None) is world for d in devices)
    with rig:
        depth = rig.depth.read()
        assert depth.depth_m.shape == (424, 512) and depth.depth_m.dtype == np.float32
        assert np.isnan(depth.depth_m).any() and np.nanmin(depth.depth_m) > 0.5
        assert rig.tactile.sensor_id.startswith("sim-gs-")


def test_depth_sees_the_cloth_height():
    world = World(small_rig(), 5, 0, 1)
    ideal = world.depth_renderer.ideal_depth(world.scene)
    flat = world.depth_renderer.ideal_depth(dataclasses.replace(world.scene, height_m=world.scene.height_m * 0))
    assert np.nanmax(flat - ideal) > 0.004  # folds are closer to the camera than the bare table


def test_closure_reaches_the_force_limit_with_blank_frames_first():
    world = World(small_rig(readout="ideal"), 3, 0, 0)
    kinds = []
    for it in range(6):
        world.begin_iteration(it)
        frames, forces, kind = oracle_grasp(world, it)
        kinds.append(kind)
        if kind == "hold":
            assert forces[0] == 0.0 and forces[-1] == pytest.approx(20.0)
            assert 10 <= len(frames) <= 45
            verdict = judge_contact(np.stack(frames), frames[0], downscale=1)  # frames are 160x120 here
            assert verdict.contact and verdict.frame_scores[1] < 0.015  # blank first, contact at the end
    assert "hold" in kinds


def test_world_clock_is_virtual_and_moves_advance_it():
    world = World(small_rig(readout="ideal"), 1, 0, 0)
    t0 = world.clock_s
    world.move_arm(Pose(0.1, 0.0, 0.15, 0.0), 0.1, 0.3)
    assert world.clock_s - t0 == pytest.approx(1.0 + np.hypot(0.1, 0.0) / 0.1 - 1.0 + 0.1 / 0.3, rel=0.2)
    t1 = world.clock_s
    world.tactile_frame()
    assert world.clock_s - t1 == pytest.approx(1 / 30)


def run_iterations(indices, session_seed=9):
    rig = build_rig(small_rig(), seed=session_seed, garment_id=11)
    world = rig.context.shared["world"]
    out = {}
    with rig:
        for k in indices:
            rig.begin_iteration(k)
            depth = rig.depth.read().depth_m
            frames, _, _ = oracle_grasp(world, 0)
            out[k] = (depth, np.stack(frames))
    return out


def test_iteration_k_is_bit_identical_resumed_or_not():
    straight = run_iterations([0, 1, 2])
    resumed = run_iterations([2])
    d1, f1 = straight[2]
    d2, f2 = resumed[2]
    assert np.array_equal(d1, d2, equal_nan=True) and np.array_equal(f1, f2)
    assert not np.array_equal(straight[0][1][-1], f1[-1])  # the cloth resettled between iterations


def test_forced_faults_raise_device_errors():
    rig = build_rig(small_rig({"depth_missing": 1.0, "gripper_timeout": 1.0, "arm_protective_stop": 1.0}),
                    seed=1, garment_id=2)
    with rig:
        rig.begin_iteration(0)
        with pytest.raises(DeviceError):
            rig.depth.read()
        rig.depth.read()  # a retry gets a frame
        with pytest.raises(DeviceError):
            rig.arm.move_linear(Pose(0.0, 0.0, 0.05, 0.0), 0.05, 0.3)
        assert rig.arm.state().protective_stop
        rig.arm.move_linear(Pose(0.0, 0.0, 0.15, 0.0), 0.05, 0.3)
        rig.gripper.start_grasp(4.0, 20.0)
        with pytest.raises(DeviceError):
            for _ in range(40):
                rig.tactile.read()
                rig.gripper.read()
        rig.gripper.release(60.0, 50.0)
        rig.gripper.read()


def test_frame_drops_return_late_and_disconnect_raises():
    rig = build_rig(small_rig({"gelsight_frame_drop": 1.0}), seed=1, garment_id=2)
    with rig:
        rig.begin_iteration(0)
        rig.gripper.start_grasp(4.0, 20.0)
        times = [rig.tactile.read().time_s for _ in range(25)]
        assert max(np.diff(times)) > 1.5 / 30
    rig = build_rig(small_rig({"gelsight_disconnect": 1.0}), seed=1, garment_id=2)
    with rig:
        rig.begin_iteration(0)
        rig.gripper.start_grasp(4.0, 20.0)
        with pytest.raises(DeviceError):
            for _ in range(12):
                rig.tactile.read()
        rig.begin_iteration(1)
        rig.tactile.read()


def test_bad_fault_probability_is_a_config_error():
    with pytest.raises(RigConfigError):
        World(small_rig({"gripper_timeout": 2.0}), 1)


def test_depth_camera_gives_a_colour_image_only_when_the_rig_asks():
    cfg = small_rig()
    assert World(cfg, 9, 0, 3).rgb_image() is None
    depth = cfg.devices["depth"]
    cfg = dataclasses.replace(cfg, devices={**cfg.devices, "depth": dataclasses.replace(
        depth, params={**depth.params, "rgb": True})})
    rig = build_rig(cfg, seed=3, garment_id=9)  # a dye that stands out from the table
    with rig:
        frame = rig.depth.read()
    assert frame.rgb is not None and frame.rgb.shape == (424, 512, 3) and frame.rgb.dtype == np.uint8
    world = rig.context.shared["world"]
    cloth = frame.depth_m < np.nanmedian(frame.depth_m[:, :40]) - 0.004  # clearly above the bare table
    table_rgb = frame.rgb[:, :40].reshape(-1, 3).mean(0)
    assert np.abs(frame.rgb[cloth].mean(0) - table_rgb).max() > 5  # the garment's dye, not the table
    assert frame.rgb[cloth].std() > 3  # shaded by its folds
    assert np.array_equal(world.rgb_image(), world.rgb_image())  # seeded per iteration


def test_hold_chance_follows_the_fold_physics():
    from clothcli.sim.physics import hold_probability

    base = dict(engagement_mm=10.0, caught_width_mm=15.0, angle_to_fold_rad=0.1, friction=0.55, bending_mm=15.0,
                thickness_mm=0.6, pinned_mm=0.0)
    p = hold_probability(**base)
    assert 0.2 < p < 0.95  # neither a sure thing nor hopeless for an ordinary fold
    assert hold_probability(**{**base, "engagement_mm": 4.0}) < p  # little cloth above the fingertips
    assert hold_probability(**{**base, "caught_width_mm": 40.0}) < p  # broad low fold buckles out
    assert hold_probability(**{**base, "angle_to_fold_rad": 1.2}) < p  # closing along the fold pushes it aside
    assert hold_probability(**{**base, "friction": 0.25}) < p  # satin on the gel
    assert hold_probability(**{**base, "bending_mm": 35.0}) < p  # stiff cloth springs out
    assert hold_probability(**{**base, "pinned_mm": 4.0}) < 0.5 * p  # a finger landed on the flank


def test_analytic_optics_stand_in_when_the_calibration_is_absent():
    from clothcli.sim.gelsight import OpticalModel, analytic_calibration

    optics = OpticalModel(analytic_calibration(), 160, 120)
    yy, xx = np.mgrid[0:120, 0:160]
    r2 = (yy - 60) ** 2 + (xx - 80) ** 2
    press = np.where(r2 < 400, 0.5 * (1 - r2 / 400), 0.0).astype(np.float32)
    fast, _ = optics.intensity_change(press)
    exact = optics.intensity_change_exact(press)
    assert np.abs(exact).max() > 20 and np.abs(fast - exact).mean() < 0.5
