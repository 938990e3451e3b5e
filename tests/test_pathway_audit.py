"""bench/pathway_audit.py: how far a property's physical cause moves the rendered frame, with all else held."""

from __future__ import annotations

import numpy as np
import pytest
from bench_scripts import load_bench

from clothcli.sim.garments import generate_garment
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.sensors import SimSensor, sensor_spec


@pytest.fixture(scope="module")
def audit():
    return load_bench("pathway_audit")


def test_the_fine_detail_is_the_band_s_share_of_a_pattern_and_nothing_for_a_flat_change(audit):
    mm_per_px = 0.059
    h, w = 120, 160
    pressed = np.ones((h, w), bool)
    flat = np.full((h, w, 3), 40.0, np.float32)
    assert audit.fine_detail(flat, pressed, mm_per_px) == pytest.approx([0.0] * len(audit.BANDS_MM), abs=1e-4)
    xx = np.arange(w, dtype=np.float32)[None, :, None] * mm_per_px
    details = []
    for period_mm in (0.25, 0.5, 1.0):  # about each band's own period
        stripes = flat + 10.0 * np.sin(2 * np.pi * xx / period_mm) * np.ones((h, 1, 3), np.float32)
        details.append(audit.fine_detail(stripes, pressed, mm_per_px))
    assert [int(np.argmax(d)) for d in details] == [0, 1, 2]  # each period peaks in its own band
    assert np.isnan(audit.fine_detail(flat, np.zeros((h, w), bool), mm_per_px)).all()  # no press: no reading


def test_a_deeper_relief_reads_as_more_fine_detail(audit):
    sensor = SimSensor(sensor_spec(0), OpticalModel(load_calibration(), 160, 120))
    garment = next(g for g in (generate_garment(0, i) for i in range(1, 60)) if g.texture.amplitude_mm > 0.03)
    absent, drawn, rougher = (audit.reading(sensor, garment, "amplitude_mm", s, audit.FORCE_LIMIT_N)
                              for s in (0.0, 1.0, 4.0))
    assert np.all(np.asarray(rougher) > np.asarray(absent))
    assert np.asarray(drawn)[1] > np.asarray(absent)[1]
