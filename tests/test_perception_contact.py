"""The contact verdict on REAL GelSight frames (both taxim packs) and on the simulator's five sensors.

Goals from issue 12: every real press of both packs is a contact at 640x480, 320x240 and 160x120, and the
real background is no contact under every drift a real sensor shows between background and grasp: brightness
±10 levels, gain ±8 %, one LED ±8 levels, vignetting ±5 % at the corners, noise σ 3, shifts up to 2 px
(sub-pixel too), JPEG quality 50 and 75, and combinations of all of them; so is the far field of every real
press frame (how that real frame differs from f0 away from the press), under a combined drift too.
"""

import numpy as np
import pytest

from clothcli.perception.contact import VERDICT_VERSION, judge_contact
from clothcli.perception.frames import sequence_indices
from clothcli.sim.drift import DriftMagnitudes, apply_drift, draw_drift
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.sensors import SimSensor, sensor_spec
from clothcli.sim.taxim_packs import load_ball_presses, verdict_cases

SIZES = [(640, 480), (320, 240), (160, 120)]


def test_the_verdict_version_marks_the_drift_robust_measure():
    assert VERDICT_VERSION == 2


@pytest.mark.parametrize("size", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
@pytest.mark.parametrize("sensor", ["gelsight", "gelsight_mini"])
def test_real_presses_are_contact_and_drifted_backgrounds_are_not(sensor, size):
    presses = load_ball_presses(sensor)
    assert presses is not None, "the taxim package (a dependency) ships these frames"
    background, cases = verdict_cases(presses, size)
    wrong = []
    for case in cases:
        verdict = judge_contact(case.frame_rgb[None], background)
        if verdict.contact != case.contact:
            wrong.append(f"{case.name}: score {verdict.score:.4f}")
    n_pos = sum(c.contact for c in cases)
    print(f"{sensor} {size}: {n_pos} presses, {len(cases) - n_pos} drifted backgrounds, {len(wrong)} wrong")
    assert not wrong, f"{len(wrong)} of {len(cases)} wrong: " + "; ".join(wrong[:8])


@pytest.fixture(scope="module")
def optics():
    return OpticalModel(load_calibration(), 160, 120)


def _press(optics, radius_px: float, depth_mm: float) -> np.ndarray:
    yy, xx = np.mgrid[0:optics.height, 0:optics.width]
    r2 = (yy - optics.height / 2) ** 2 + (xx - optics.width / 2) ** 2
    return np.where(r2 < radius_px**2, depth_mm * (1 - r2 / radius_px**2), 0.0).astype(np.float32)


@pytest.mark.parametrize("index", range(5))
def test_blank_is_no_contact_and_a_press_is_contact_on_every_sensor(optics, index):
    """The five simulated sensors (backgrounds, gains, markers differ), with the simulator's own drift."""
    sensor = SimSensor(sensor_spec(index), optics)
    rng = np.random.default_rng(index)
    background = sensor.blank(rng)
    drift = draw_drift(DriftMagnitudes(brightness=10.0, gain=0.08, led=8.0, vignetting=0.05), rng)
    blanks = np.stack([apply_drift(sensor.blank(rng), drift) for _ in range(6)])
    verdict = judge_contact(blanks, background)
    assert not verdict.contact and verdict.score < 0.005
    growing = [apply_drift(sensor.render(_press(optics, r, 1.0), (1.0, 0.0), 0.0, rng), drift)
               for r in (2.0, 10.0, 20.0, 30.0)]
    frames = np.stack([*blanks[:3], *growing])
    verdict = judge_contact(frames, background)
    assert verdict.contact and verdict.max_contact_index == 6  # the largest press
    assert (verdict.frame_scores[:3] < 0.005).all()
    idx = sequence_indices(verdict.max_contact_index, len(frames))
    assert idx[-1] == verdict.max_contact_index and len(idx) == 9


def test_the_change_map_given_the_first_frame_is_the_verdicts_measure(optics):
    """contact_map with the video's first frame scores exactly as judge_contact does (the review views draw it)."""
    from clothcli.perception.contact import PIXEL_THRESHOLD, contact_map

    sensor = SimSensor(sensor_spec(2), optics)
    rng = np.random.default_rng(7)
    background = sensor.blank(rng)
    drift = draw_drift(DriftMagnitudes(brightness=10.0, gain=0.08, led=8.0, vignetting=0.05), rng)
    frames = np.stack([apply_drift(sensor.blank(rng), drift),
                       apply_drift(sensor.render(_press(optics, 40.0, 1.0), (1.0, 0.0), 0.0, rng), drift)])
    verdict = judge_contact(frames, background)
    share = float((contact_map(frames[1], background, first_frame=frames[0]) > PIXEL_THRESHOLD).mean())
    assert verdict.contact and share == pytest.approx(verdict.frame_scores[1], abs=1e-6)
