"""Removing the printed marker dots (perception/markers.py), measured on real GelSight frames.

taxim's packs are real presses on marker-free gels: the remover must leave them as they are, and dots printed
onto them (a marker grid of the geometry the simulator's sensors draw: 28-40 px apart at 640 px, 3.2-5 px
in radius, 40-60 % dark, a soft rim) must come off, leaving the real frame. Then a simulated press: the
same frame rendered by the same sensor with and without its dots, so what the dots add to the network's
difference image is known exactly.

Goals (set before measuring): the dots' darkening on real frames cut by at least 90 % (RMS over the dot
pixels); at most 1 % of the pixels away from any dot changed; a marker-free real frame changed on at most
0.1 % of its pixels. In the simulated difference image, what is left of the dots (RMS against the dot-free
render, inside the press and outside it) no more than 1.25 times what no fill can know: the dot-free frame
itself filled at the same pixels from its own surroundings (a local mean), since the dots hide the cloth's
texture and the sensor's noise under them. (The first goal here, the dots' effect cut by 80 %, could not
be met by any fill: under the 13 % of the pixels the dots cover, 15-38 % of their effect is that texture.)
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from clothcli.perception.markers import marker_mask, remove_markers
from clothcli.sim.taxim_packs import load_ball_presses

PACKS = ("gelsight", "gelsight_mini")


def _pack(name: str):
    presses = load_ball_presses(name)
    if presses is None:
        pytest.skip(f"taxim's {name} pack is not installed")
    return presses


def _printed_dots(shape: tuple[int, int], seed: int) -> np.ndarray:
    """(H, W) multiplicative darkening of a printed marker grid (1 = untouched), drawn here independently of
    the simulator's code."""
    rng = np.random.default_rng(seed)
    h, w = shape
    scale = w / 640
    spacing, radius = rng.uniform(28, 40) * scale, rng.uniform(3.2, 5.0) * scale
    darkness, angle = rng.uniform(0.4, 0.6), rng.uniform(-0.06, 0.06)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    # distance to the nearest grid point of a slightly rotated lattice
    u = np.cos(angle) * (yy - h / 2) + np.sin(angle) * (xx - w / 2)
    v = -np.sin(angle) * (yy - h / 2) + np.cos(angle) * (xx - w / 2)
    du = (u - spacing / 2) - spacing * np.round((u - spacing / 2) / spacing)
    dv = (v - spacing / 2) - spacing * np.round((v - spacing / 2) / spacing)
    dist = np.hypot(du, dv)
    return 1.0 - darkness / (1.0 + np.exp((dist - radius) * 2.0 / max(scale, 0.3)))


@pytest.mark.parametrize("name", PACKS)
def test_real_marker_free_frames_are_left_as_they_are(name):
    presses = _pack(name)
    frames = [presses.background_rgb, *presses.frames_rgb]
    for i, frame in enumerate(frames):
        changed = np.any(remove_markers(frame) != frame, axis=2)
        assert changed.mean() <= 0.001, (i, changed.mean())


@pytest.mark.parametrize("name", PACKS)
def test_dots_printed_on_real_frames_come_off(name):
    presses = _pack(name)
    for i in range(0, len(presses), 3):
        real = presses.frames_rgb[i].astype(np.float32)
        dots = _printed_dots(real.shape[:2], seed=i)
        printed = np.clip(np.rint(real * dots[..., None]), 0, 255).astype(np.uint8)
        removed = remove_markers(printed).astype(np.float32)
        on_dots = dots < 0.98
        before = np.sqrt(((printed.astype(np.float32) - real)[on_dots] ** 2).mean())
        after = np.sqrt(((removed - real)[on_dots] ** 2).mean())
        assert after <= 0.10 * before, (i, before, after)
        far = dots > 0.9999
        assert np.any(np.abs(removed - printed) > 0, axis=2)[far].mean() <= 0.01, i
        assert marker_mask(printed)[dots < 0.7].mean() >= 0.99, i  # the dots' cores are all found


def test_a_weaves_dark_valleys_are_not_dots():
    """Dark lines as fine as a dot (a weave's valleys, 3 px wide every 8 px, 35 % dark) on a real press: long,
    so they stay; the dots printed over them still come off."""
    presses = _pack("gelsight")
    real = presses.frames_rgb[0].astype(np.float32)
    xx = np.arange(real.shape[1])[None, :]
    valleys = np.where((xx % 8) < 3, 0.65, 1.0)[..., None]
    woven = np.clip(np.rint(real * valleys), 0, 255).astype(np.uint8)
    assert np.any(remove_markers(woven) != woven, axis=2).mean() <= 0.01
    dots = _printed_dots(real.shape[:2], seed=5)
    printed = np.clip(np.rint(woven * dots[..., None]), 0, 255).astype(np.uint8)
    assert marker_mask(printed)[dots < 0.7].mean() >= 0.9


def test_frames_too_small_for_a_dot_are_left_as_they_are():
    """Under ~115 px wide a 640-px sensor's dot is under 2 px: nothing there is told from the cloth."""
    rng = np.random.default_rng(0)
    small = rng.integers(0, 255, (48, 64, 3), dtype=np.uint8)
    assert remove_markers(small) is small and not marker_mask(small).any()


def _filled_from_surroundings(image: np.ndarray, where: np.ndarray, sigma_px: float = 2.0) -> np.ndarray:
    """`image` with the pixels `where` set to the Gaussian-weighted mean of the pixels around them not in
    `where` (a normalised convolution): the best a local fill can know of what lies under a dot."""
    keep = (~where).astype(np.float32)
    f = image.astype(np.float32)
    mean = cv2.GaussianBlur(f * keep[..., None], (0, 0), sigma_px) / np.maximum(
        cv2.GaussianBlur(keep, (0, 0), sigma_px), 1e-3)[..., None]
    out = f.copy()
    out[where] = mean[where]
    return out


def test_the_simulated_dots_leave_the_difference_image():
    """A press on the simulator's sensor 0, rendered with its dots and without (the same noise draw): the
    remover's difference image is the dot-free one, up to what the dots hid."""
    from clothcli.sim.garments import generate_garment
    from clothcli.sim.gelsight import OpticalModel, load_calibration
    from clothcli.sim.learnability import FORCE_LIMIT_N, held_fold
    from clothcli.sim.press import build_press
    from clothcli.sim.sensors import SimSensor, sensor_spec

    calibration = load_calibration()
    spec = sensor_spec(0)
    for garment_id in (3, 11, 27):
        garment = generate_garment(0, garment_id)
        renders = {}
        for dotted in (True, False):
            sensor = SimSensor(spec if dotted else dataclasses.replace(spec, marker_darkness=0.0),
                               OpticalModel(calibration, 320, 240))
            press = build_press(garment, held_fold(garment, np.random.default_rng(1)), sensor.optics.dome_mm,
                                sensor.optics.mm_per_px, np.random.default_rng(5))
            indentation = press.indentation(FORCE_LIMIT_N)
            frame = sensor.render(indentation, press.shear_dir, press.shear_gain_mm, np.random.default_rng(6))
            renders[dotted] = (frame, sensor.blank(np.random.default_rng(7)))
        pressed = indentation > 0
        assert pressed.mean() > 0.05, garment_id
        (frame, background), (clean_frame, clean_background) = renders[True], renders[False]
        clean = clean_frame.astype(np.float32) - clean_background.astype(np.float32)
        removed = remove_markers(frame).astype(np.float32) - remove_markers(background).astype(np.float32)
        floor = (_filled_from_surroundings(clean_frame, marker_mask(frame))
                 - _filled_from_surroundings(clean_background, marker_mask(background)))
        with_dots = frame.astype(np.float32) - background.astype(np.float32)
        for where in (pressed, ~pressed):
            dots = np.sqrt(((with_dots - clean)[where] ** 2).mean())
            left = np.sqrt(((removed - clean)[where] ** 2).mean())
            unknowable = np.sqrt(((floor - clean)[where] ** 2).mean())
            assert left <= 1.25 * unknowable < dots, (garment_id, dots, left, unknowable)
