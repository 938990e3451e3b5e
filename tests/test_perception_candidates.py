"""Wrinkle candidates and the grip yaw on analytic ridges: known angle → perpendicular yaw within 5°."""

import numpy as np
import pytest
from perception_scenes import SIM_K, SIM_T, distance_to_line, render_depth, ridge

from clothcli.perception.candidates import CandidateParams, wrinkle_candidates
from clothcli.perception.grip import gripper_yaw_rad, wrap_half_turn, wrinkle_direction_rad
from clothcli.perception.world_frame import GridSpec, WorldGrid, depth_to_world_grid

SPEC = GridSpec((-0.40, 0.40), (-0.35, 0.35), resolution_mm=2.5)
REACH = ((-0.40, 0.40), (-0.35, 0.35))


def _angle_error_deg(a, b):
    return np.rad2deg(np.abs(wrap_half_turn(np.asarray(a) - np.asarray(b))))


def _analytic_grid(height, spec=SPEC, noise_m=0.0, seed=0):
    rows, cols = spec.shape
    x = spec.x_range_m[0] + spec.cell_m * np.arange(cols)
    y = spec.y_range_m[0] + spec.cell_m * np.arange(rows)
    gx, gy = np.meshgrid(x, y)
    z = height(gx, gy) + np.random.default_rng(seed).normal(0, noise_m, gx.shape)
    return WorldGrid(z.astype(np.float32), (spec.x_range_m[0], spec.y_range_m[0]), spec.resolution_mm)


@pytest.mark.parametrize("angle_deg", [0.0, 30.0, 72.0, -45.0, 90.0])
def test_ridge_at_known_angle_gives_perpendicular_yaw(angle_deg):
    angle = np.deg2rad(angle_deg)
    grid = _analytic_grid(ridge(angle, offset_m=0.03), noise_m=0.0005)
    cands = wrinkle_candidates(grid, REACH)
    on_ridge = distance_to_line(cands.x_m, cands.y_m, angle, 0.03) < 0.005
    inner = on_ridge & (np.abs(cands.x_m) < 0.2) & (np.abs(cands.y_m) < 0.15)  # away from the garment's edges
    assert inner.sum() >= 5
    assert _angle_error_deg(cands.wrinkle_direction_rad[inner], angle).max() < 5.0
    assert _angle_error_deg(cands.yaw_rad[inner], angle + np.pi / 2).max() < 5.0
    # the candidates lie on the top of the wrinkle, at its height
    np.testing.assert_allclose(cands.z_m[inner], 0.034, atol=0.002)


def test_through_the_camera_the_strongest_candidates_are_on_the_wrinkle():
    angle = np.deg2rad(-20)
    height = ridge(angle, height_m=0.025, width_m=0.01, offset_m=-0.02)
    depth = render_depth(height)
    depth += np.random.default_rng(1).normal(0, 0.001, depth.shape).astype(np.float32)  # ToF noise ~1 mm
    grid = depth_to_world_grid(depth, SIM_K, SIM_T, SPEC)
    cands = wrinkle_candidates(grid, REACH)
    top = cands.take(np.arange(min(10, len(cands))))
    assert len(top) == 10
    assert (distance_to_line(top.x_m, top.y_m, angle, -0.02) < 0.006).all()
    assert _angle_error_deg(top.yaw_rad, angle + np.pi / 2).max() < 5.0
    direction = wrinkle_direction_rad(grid, (top.x_m[0], top.y_m[0]))
    assert _angle_error_deg(direction, angle) < 5.0


def test_several_widths_are_found_on_different_pyramid_levels():
    narrow = ridge(np.deg2rad(10), height_m=0.02, width_m=0.004, offset_m=-0.1)
    wide = ridge(np.deg2rad(10), height_m=0.04, width_m=0.03, offset_m=0.08, base_m=0.0)
    grid = _analytic_grid(lambda x, y: narrow(x, y) + wide(x, y))
    cands = wrinkle_candidates(grid, REACH)
    near_narrow = distance_to_line(cands.x_m, cands.y_m, np.deg2rad(10), -0.1) < 0.005
    near_wide = distance_to_line(cands.x_m, cands.y_m, np.deg2rad(10), 0.08) < 0.01
    assert near_narrow.any() and near_wide.any()
    assert np.median(cands.level[near_wide]) > np.median(cands.level[near_narrow])


def test_flat_garment_and_bare_table_give_no_candidates():
    flat = _analytic_grid(ridge(0.0, height_m=0.0), noise_m=0.0005, seed=3)
    inner = wrinkle_candidates(flat, ((-0.2, 0.2), (-0.15, 0.15)))
    assert len(inner) == 0  # only the garment's outline could be a candidate, and it is out of reach here
    table = _analytic_grid(lambda x, y: np.zeros_like(x), noise_m=0.0005)
    assert len(wrinkle_candidates(table, REACH)) == 0


def test_candidates_stay_inside_the_reach_box_with_margin():
    grid = _analytic_grid(ridge(np.deg2rad(60), half_size_m=(0.38, 0.33)))
    reach = ((-0.1, 0.4), (-0.35, 0.05))
    cands = wrinkle_candidates(grid, reach, margin_m=0.03)
    assert len(cands) > 0
    assert (cands.x_m >= -0.07).all() and (cands.x_m <= 0.37).all()
    assert (cands.y_m >= -0.32).all() and (cands.y_m <= 0.02).all()


def test_unknown_cells_do_not_make_fake_wrinkles():
    grid = _analytic_grid(ridge(0.0, height_m=0.0, base_m=0.01))
    z = grid.z_m.copy()
    z[100:130, 150:200] = np.nan  # an occlusion shadow in the middle of a flat garment
    cands = wrinkle_candidates(WorldGrid(z, grid.origin_xy_m, grid.resolution_mm), ((-0.2, 0.2), (-0.15, 0.15)))
    assert len(cands) == 0


@pytest.mark.parametrize("separation_m", [0.008, 0.02])
def test_merge_keeps_candidates_apart(separation_m):
    """No two candidates closer than the configured separation, and the ridge still gets several."""
    grid = _analytic_grid(ridge(np.deg2rad(15)))
    cands = wrinkle_candidates(grid, REACH, params=CandidateParams(min_separation_m=separation_m))
    pts = np.stack([cands.x_m, cands.y_m], 1)
    d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1)) + np.eye(len(pts))
    assert len(pts) >= 5
    assert d.min() >= separation_m - 1e-9


def test_gripper_yaw_is_perpendicular_and_wrapped():
    assert float(gripper_yaw_rad(0.0)) == pytest.approx(-np.pi / 2)
    assert float(gripper_yaw_rad(np.deg2rad(30))) == pytest.approx(np.deg2rad(-60))
    assert -np.pi / 2 <= float(gripper_yaw_rad(np.deg2rad(89.0))) < np.pi / 2
