"""The simulated GelSight: its model chosen in the rig file (the lab GelSight or the GelSight Mini, each on its
own real calibration), and the seeded drift between the background frame and the grasp (issue 12)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from clothcli.errors import RigConfigError
from clothcli.perception.contact import judge_contact
from clothcli.rig.config import load_rig
from clothcli.sim.drift import DriftMagnitudes
from clothcli.sim.oracle import oracle_grasp
from clothcli.sim.world import World


def rig(model: str | None = None, drift: dict | None = None, width: int = 160, height: int = 120):
    cfg = load_rig()
    devices = dict(cfg.devices)
    params = {**devices["tactile"].params, "width": width, "height": height}
    if model is not None:
        params["model"] = model
    devices["tactile"] = dataclasses.replace(devices["tactile"], params=params)
    sim = dict(cfg.sim)
    if drift is not None:
        sim["drift"] = drift
    return dataclasses.replace(cfg, devices=devices, sim=sim)


def background_and_grasp(world: World, iteration: int) -> tuple[np.ndarray, list[np.ndarray], str]:
    world.begin_iteration(iteration)
    background = world.render_tactile()  # above the cloth, before the closure: as the procedure takes it
    frames, _, kind = oracle_grasp(world, iteration)
    return background, frames, kind


def test_the_mini_is_its_own_sensor_on_its_own_calibration():
    mini, lab = World(rig("gelsight_mini"), 3, 0, 0), World(rig(), 3, 0, 0)
    assert mini.sensor_id.startswith("sim-gsmini-") and lab.sensor_id.startswith("sim-gs-")
    assert mini.describe()["calibration"].startswith("gelsight_mini")
    assert mini.sensor.optics.mm_per_px > lab.sensor.optics.mm_per_px  # its wider field of view
    assert np.abs(mini.sensor.optics.background_rgb - lab.sensor.optics.background_rgb).mean() > 10
    holds = 0
    for it in range(6):
        background, frames, kind = background_and_grasp(mini, it)
        verdict = judge_contact(np.stack(frames), background)
        if kind == "hold":
            holds += 1
            assert verdict.contact
        if kind == "miss":
            assert not verdict.contact
    assert holds


def test_an_unknown_sensor_model_is_one_clear_error():
    with pytest.raises(RigConfigError, match="gelsight, gelsight_mini"):
        World(rig("digit"), 1, 0, 0)


@pytest.mark.parametrize("bad", [{"gain": -0.1}, {"led": "8"}, {"gain": 1.5}, {"flicker": 1.0}, [1, 2]])
def test_bad_drift_magnitudes_are_one_clear_error(bad):
    with pytest.raises(RigConfigError, match="sim.drift"):
        World(rig(drift=bad), 1, 0, 0)


def test_the_grasp_drifts_from_its_background_seeded_per_iteration():
    """The closure's frames carry the iteration's drift, the background frame before it does not; a miss (the
    gel untouched) is still no contact; the same seed draws the same drift."""
    magnitudes = {"brightness": 10.0, "gain": 0.08, "led": 8.0, "vignetting": 0.05}
    world = World(rig(drift=magnitudes), 2, 0, 5)
    drifts, misses = [], 0
    for it in range(8):
        background, frames, kind = background_and_grasp(world, it)
        drifts.append(world.drift)
        # the first closure frame is blank (the fingers have not reached the cloth): only the drift differs
        shift = frames[0].astype(float).mean(axis=(0, 1)) - background.astype(float).mean(axis=(0, 1))
        expected = (np.asarray(world.drift.led_rgb) + world.drift.brightness
                    + (world.drift.gain - 1.0) * background.astype(float).mean(axis=(0, 1)))
        assert np.abs(shift - expected).max() < 4.0
        if kind == "miss":
            misses += 1
            assert not judge_contact(np.stack(frames), background).contact
    assert len({d.brightness for d in drifts}) == 8  # a new drift each iteration
    assert max(abs(d.brightness) for d in drifts) <= 10.0 and max(abs(d.gain - 1) for d in drifts) <= 0.08
    again = World(rig(drift=magnitudes), 2, 0, 5)
    again.begin_iteration(3)
    assert again.drift == drifts[3]


def test_no_drift_when_the_rig_file_sets_none():
    world = World(rig(drift={}), 2, 0, 5)
    background, frames, _ = background_and_grasp(world, 0)
    assert world.drift is None
    assert abs(frames[0].astype(float).mean() - background.astype(float).mean()) < 0.5
    assert not DriftMagnitudes.from_config({}).any
