"""The contact verdict on the simulator's five GelSight sensors (different backgrounds, gains, markers).

The frames come from the simulated sensor (its real taxim calibration where installed): blank frames
against the sensor's own background are no contact on every sensor, and a press of a few millimetres
radius is contact on every sensor, whatever its lighting.
"""

import numpy as np
import pytest

from clothcli.perception.contact import judge_contact
from clothcli.perception.frames import sequence_indices
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.sensors import SimSensor, sensor_spec


@pytest.fixture(scope="module")
def optics():
    return OpticalModel(load_calibration(), 160, 120)


def _press(optics, radius_px: float, depth_mm: float) -> np.ndarray:
    yy, xx = np.mgrid[0:optics.height, 0:optics.width]
    r2 = (yy - optics.height / 2) ** 2 + (xx - optics.width / 2) ** 2
    return np.where(r2 < radius_px**2, depth_mm * (1 - r2 / radius_px**2), 0.0).astype(np.float32)


@pytest.mark.parametrize("index", range(5))
def test_blank_is_no_contact_and_a_press_is_contact_on_every_sensor(optics, index):
    sensor = SimSensor(sensor_spec(index), optics)
    rng = np.random.default_rng(index)
    background = sensor.blank(rng)
    blanks = np.stack([sensor.blank(rng) for _ in range(6)])
    verdict = judge_contact(blanks, background)
    assert not verdict.contact and verdict.score < 0.005
    growing = [sensor.render(_press(optics, r, 1.0), (1.0, 0.0), 0.0, rng) for r in (2.0, 10.0, 20.0, 30.0)]
    frames = np.stack([*blanks[:3], *growing])
    verdict = judge_contact(frames, background)
    assert verdict.contact and verdict.max_contact_index == 6  # the largest press
    assert (verdict.frame_scores[:3] < 0.005).all()
    idx = sequence_indices(verdict.max_contact_index, len(frames))
    assert idx[-1] == verdict.max_contact_index and len(idx) == 9
