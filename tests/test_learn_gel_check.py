"""The gel check (learn/gel_check.py): a deposit on the gel shows in the no-contact background as a dark spot
against the same gel's usual background, which the network's input (frame minus background) cancels."""

from __future__ import annotations

import numpy as np
import pytest

from clothcli.learn.gel_check import DARKER_LEVELS, MIN_BACKGROUNDS, deposit_share, reference_backgrounds
from clothcli.learn.grip_judge import gel_deposit
from clothcli.learn.preprocess import resize_to
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.press import Smudge
from clothcli.sim.sensors import SimSensor, sensor_spec

INPUT_HW = (64, 80)


@pytest.fixture(scope="module")
def sensor():
    return SimSensor(sensor_spec(2), OpticalModel(load_calibration(), 320, 240))


def _backgrounds(sensor, n, seed=0, smudge=None):
    optics = sensor.optics
    reflectance = None if smudge is None else smudge.reflectance((optics.height, optics.width), optics.mm_per_px)
    return [sensor.blank(np.random.default_rng([seed, i]), reflectance) for i in range(n)]


def test_each_gels_reference_is_the_median_of_its_backgrounds_and_ignores_the_odd_smudged_one(sensor):
    smudge = Smudge((0.5, 0.5), 4.0, 0.1, opacity=0.7)
    clean = _backgrounds(sensor, 8)
    pairs = [("gs-2", b) for b in clean] + [("gs-2", _backgrounds(sensor, 1, seed=9, smudge=smudge)[0])]
    pairs += [("gs-7", b) for b in clean[:MIN_BACKGROUNDS - 1]]  # too few to know that gel's usual background
    references = reference_backgrounds(pairs, INPUT_HW)
    assert list(references) == ["gs-2"]
    reference = references["gs-2"]
    assert reference.shape == (*INPUT_HW, 3) and reference.dtype == np.uint8
    usual = resize_to(sensor.blank_rgb.clip(0, 255).astype(np.uint8), INPUT_HW).astype(np.float32)
    assert np.abs(reference.astype(np.float32) - usual).max() <= 2.0  # the noise averaged out, the smudge ignored


def test_a_deposit_shows_as_its_share_of_the_image_and_a_clean_gel_as_none(sensor):
    reference = reference_backgrounds([("gs-2", b) for b in _backgrounds(sensor, 9)], INPUT_HW)["gs-2"]
    assert max(deposit_share(b, reference) for b in _backgrounds(sensor, 20, seed=1)) == 0.0  # noise: never
    optics = sensor.optics
    for radius_mm, opacity in ((2.0, 0.5), (4.0, 0.7), (6.0, 0.3)):
        smudge = Smudge((0.5, 0.5), radius_mm, 0.1, opacity)
        share = deposit_share(_backgrounds(sensor, 1, seed=2, smudge=smudge)[0], reference)
        # where the deposit takes DARKER_LEVELS of a ~130-level background: cover > DARKER_LEVELS / (130 opacity)
        cover = smudge.cover((optics.height, optics.width), optics.mm_per_px)
        darker = (sensor.blank_rgb.mean(axis=2) * opacity * cover) > DARKER_LEVELS
        assert share == pytest.approx(darker.mean(), abs=0.02) and share > 0.02
    assert deposit_share(_backgrounds(sensor, 1)[0], None) is None


def test_the_judge_checks_a_background_only_against_its_own_gels_reference(sensor):
    reference = reference_backgrounds([("gs-2", b) for b in _backgrounds(sensor, 9)], INPUT_HW)["gs-2"]
    smudged = _backgrounds(sensor, 1, seed=3, smudge=Smudge((0.4, 0.6), 4.0, 0.1, 0.6))[0]
    judge = {"gel_references": {"gs-2": reference}}
    assert gel_deposit(judge, smudged, "gs-2") > 0.05
    assert gel_deposit(judge, smudged, "gs-3") is None  # a gel the model never saw
    assert gel_deposit(judge, smudged, None) is None  # a video: no sensor id
    assert gel_deposit({"stats": []}, smudged, "gs-2") is None  # a judge fitted before the check
    assert gel_deposit(None, smudged, "gs-2") is None


@pytest.mark.parametrize("sensor_name", ["gelsight", "gelsight_mini"])
def test_a_real_gels_drift_between_two_captures_is_not_a_deposit(sensor_name):
    """Real frames: each press of taxim's packs away from the ball (`far_field`) against the pack's real f0, the
    sensor's own drift between two captures. The check must flag none of them (it assumes a stable background)."""
    from clothcli.sim.taxim_packs import far_field, load_ball_presses

    presses = load_ball_presses(sensor_name)
    assert presses is not None, "taxim (a dependency) ships the packs"
    reference = resize_to(presses.background_rgb, INPUT_HW)
    shares = [deposit_share(far_field(presses, i), reference) for i in range(len(presses))]
    assert len(shares) >= 24 and max(shares) == 0.0
