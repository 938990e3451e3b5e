"""The renderer against the REAL sensor: every real ball press of both taxim packs, and their f0.

Goals from issue 12, with the issue's plain detector (|frame - f0| summed over RGB above 60 and above 30 levels,
largest blob, area-equivalent radius), each press rendered from its annotated centre and radius alone:
- the rendered blob radius within 5 % of the real blob's (median over the presses), at 60 and at 30;
- the mean change inside the annotated contact within 15 % of the real change in each colour channel: the
  signed mean (frame - f0), the issue's reading ("green under-drawn by ~40 %" on the old renderer). R and G
  are held to 15 % of the real signed mean. A channel whose real signed mean is so near zero that 15 % of it
  is below its standard error over the presses (what the real frames themselves reproduce) is held to 15 % of
  its mean magnitude instead: GelSight's blue (-1.57 levels: 15 % is 0.24, the standard error 0.38; its
  magnitude is 20.1). The mean magnitude |frame - f0| is held to 15 % too;
- the mean absolute error in the ring r..2r at most half that of drawing nothing (f0).
GelSight: all 48 presses, all goals. GelSight Mini: all 24 presses; its signed red change and its ring goal
are not met (strict xfail: the goal stays the assertion; README, "Fidelity", gives the figures and why: the
Mini pack's presses are not what its own calibration draws for any ball, any frame convention or blur).
"""

from __future__ import annotations

import numpy as np
import pytest

from clothcli.sim.fidelity import ball_penetration, distance_mm, fidelity_figures, press_depth_for_radius, render_press
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.sensors import SimSensor, sensor_spec
from clothcli.sim.taxim_packs import load_ball_presses

RADIUS_GOAL, CHANGE_GOAL, RING_GOAL = 0.05, 0.15, 0.5
MINI_NOT_MET = ("GelSight Mini: its calibration does not draw its own pack's presses for any ball "
                "(README, 'Fidelity')")


@pytest.fixture(scope="module", params=["gelsight", "gelsight_mini"])
def figures(request):
    assert load_ball_presses(request.param) is not None, "the taxim package (a dependency) ships these frames"
    figures = fidelity_figures(request.param)
    print("\n" + "\n".join(figures.lines()))
    return figures


def test_rendered_contact_has_the_real_blob_radius(figures):
    assert figures.presses == {"gelsight": 48, "gelsight_mini": 24}[figures.sensor]
    for threshold_error in figures.radius_error:
        assert abs(threshold_error) <= RADIUS_GOAL


def _mini_not_met(figures, request):
    if figures.sensor == "gelsight_mini":
        request.applymarker(pytest.mark.xfail(strict=True, reason=MINI_NOT_MET))


def test_rendered_change_magnitude_inside_the_contact_matches_each_channel(figures):
    assert np.all(np.abs(figures.change_error_rgb) <= CHANGE_GOAL)


def test_rendered_signed_change_inside_the_contact_matches_each_channel(figures, request):
    """R and G: 15 % of the real signed mean. B: the same, or 15 % of its magnitude where 15 % of its signed mean
    is below the standard error over the presses (checked here, not assumed)."""
    _mini_not_met(figures, request)
    ours, real = figures.signed_change_rgb
    assert np.all(np.abs(ours[:2] / real[:2] - 1.0) <= CHANGE_GOAL)  # red and green, by the signed mean alone
    assert abs(figures.signed_error_rgb[2]) <= CHANGE_GOAL


def test_gelsight_blue_signed_change_is_within_what_the_real_presses_reproduce(figures):
    """Why blue is held to its magnitude on the GelSight: 15 % of its signed mean is below the standard error."""
    if figures.sensor == "gelsight":
        assert figures.signed_within_spread.tolist() == [False, False, True]


def test_the_ring_around_the_contact_is_drawn(figures, request):
    _mini_not_met(figures, request)
    assert figures.ring_ratio <= RING_GOAL


@pytest.mark.parametrize("sensor", ["gelsight", "gelsight_mini"])
def test_render_press_is_the_public_way_to_render_a_real_press(sensor):
    frame = render_press(sensor, 3)
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    f0 = load_ball_presses(sensor).background_rgb
    assert np.abs(frame.astype(int) - f0).sum(axis=2).max() > 60  # a press is drawn
    with pytest.raises(ValueError, match="gelsight, gelsight_mini"):
        render_press("digit", 0)


def test_the_press_depth_puts_the_gel_contact_at_the_annotated_radius():
    """The ball goes deeper than where it meets the undeformed gel: the gel is pulled down around it."""
    presses = load_ball_presses("gelsight")
    optics = OpticalModel(load_calibration("gelsight"), 640, 480)
    centre, radius_px = presses.centres_px[0], float(presses.radii_px[0])
    depth = press_depth_for_radius(optics, centre, radius_px, 2.0)
    geometric = 2.0 - np.sqrt(2.0**2 - (radius_px * optics.mm_per_px) ** 2)  # where the ball meets the flat gel
    assert depth > geometric + 0.3
    rho = distance_mm(optics, centre)
    surface = optics.gel_surface(ball_penetration(rho, 2.0, depth))
    ring = (rho > 1.2 * radius_px * optics.mm_per_px) & (rho < 1.5 * radius_px * optics.mm_per_px)
    assert surface[ring].min() > 0.05  # mm: the gel outside the contact is sunk too


def test_blank_frame_matches_f0_statistics():
    presses = load_ball_presses("gelsight")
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
    presses = load_ball_presses("gelsight")
    optics = OpticalModel(load_calibration(), 320, 240)
    penetration = ball_penetration(distance_mm(optics, presses.centres_px[5]), 2.0, 1.8)
    fast, _ = optics.intensity_change(penetration)
    exact = optics.intensity_change_exact(penetration)
    touched = np.abs(exact).max(axis=2) > 1.0
    assert touched.sum() > 500
    assert np.abs(fast - exact)[touched].mean() < 1.0  # levels; the sensor noise alone is ~2


def test_a_flat_patch_in_contact_shows_the_zero_slope_bin_and_untouched_gel_shows_nothing():
    """The contact's own colour (README, "Fidelity"): a flat punch 0.5 mm deep; flat in contact, flat untouched."""
    optics = OpticalModel(load_calibration("gelsight"), 640, 480)
    yy, xx = np.mgrid[0:480, 0:640]
    rho = np.hypot(xx - 320, yy - 240)
    change, _ = optics.intensity_change(np.where(rho < 80, 0.5, 0.0).astype(np.float32))
    inner, far = rho < 40, rho > 250
    assert np.abs(optics.contact_rgb[inner]).mean() > 1.0  # the bin is not zero there
    assert np.abs(change[inner] - optics.contact_rgb[inner]).max() < 1.0  # levels: the tables' rounding
    assert np.all(change[far] == 0.0)  # untouched (the gel there is sunk by at most µm: no slope it shows)
    assert OpticalModel(load_calibration("gelsight_mini"), 160, 120).contact_rgb is None  # README: not the Mini's
