"""The renderer against the REAL sensor: the 48 ball presses of the taxim calibration pack, and f0."""

from __future__ import annotations

import numpy as np
import pytest

from clothcli.sim.fidelity import compare_press, load_ball_presses
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.sensors import SimSensor, sensor_spec

presses = load_ball_presses()
pytestmark = pytest.mark.skipif(presses is None, reason="taxim calibration data not installed")


def test_ball_presses_match_the_real_frames():
    """Contact circles from ours and from the real frame agree; intensity error well under the signal.

    Tolerances (full-resolution pixels, 0.0295 mm each): median centre error <= 15 px (0.45 mm), median
    radius error <= 20 px (the real frames carry an LED shadow halo our model does not draw), mean
    intensity error inside the contact <= 35 % of the real change there. Rendered at 320x240 for speed.
    """
    optics = OpticalModel(load_calibration(), 320, 240)
    results = [compare_press(optics, presses, i)[0] for i in range(0, 48, 2)]
    centre = np.median([r.centre_error_px for r in results])
    radius = np.median([r.radius_error_px for r in results])
    mae = np.mean([r.intensity_mae for r in results])
    signal = np.mean([r.real_signal for r in results])
    print(f"centre {centre:.1f}px radius {radius:.1f}px MAE {mae:.2f} of signal {signal:.2f}")
    assert centre <= 15 and radius <= 20
    assert mae <= 0.35 * signal


def test_blank_frame_matches_f0_statistics():
    sensor = SimSensor(sensor_spec(0), OpticalModel(load_calibration(), 640, 480))
    blank = sensor.blank(np.random.default_rng(0)).astype(np.float32)
    f0 = presses.background_rgb.astype(np.float32)
    unmarked = np.ones(blank.shape[:2], bool)
    for r, c in sensor.markers.astype(int):
        unmarked[max(r - 8, 0):r + 9, max(c - 8, 0):c + 9] = False
    assert np.abs(blank[unmarked].mean(0) - f0[unmarked].mean(0)).max() < 1.0
    assert np.abs(blank[unmarked].std(0) - f0[unmarked].std(0)).max() < 1.0
    noise = blank[unmarked] - f0[unmarked]
    assert 1.0 < noise.std() < 3.0  # sensor noise, not a copy of f0


def test_the_lookup_tables_reproduce_the_per_pixel_polynomial():
    """The fast renderer (slope→bin table, per-tile colour table) against the calibration's polynomial per pixel."""
    from clothcli.sim.fidelity import ball_indentation

    optics = OpticalModel(load_calibration(), 320, 240)
    indentation = ball_indentation(optics, presses.centres_px[5], presses.radii_px[5])
    fast, _ = optics.intensity_change(indentation)
    exact = optics.intensity_change_exact(indentation)
    touched = np.abs(exact).max(axis=2) > 1.0
    assert touched.sum() > 500
    assert np.abs(fast - exact)[touched].mean() < 1.0  # levels; the sensor noise alone is ~2
