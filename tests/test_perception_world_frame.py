"""D_W on a regular grid: known transform and intrinsics give back known heights (analytic scenes)."""

import numpy as np
import pytest
from perception_scenes import SIM_K, SIM_T, render_depth, ridge

from clothcli.perception.patch import crop_patch
from clothcli.perception.world_frame import GridSpec, WorldGrid, depth_to_world_grid

SPEC = GridSpec((-0.30, 0.30), (-0.25, 0.25), resolution_mm=2.5)


def _look_down_camera(yaw_rad: float, height_m: float) -> np.ndarray:
    """A camera straight above the table, turned by yaw_rad about z (optical axis pointing down)."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    down = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # x right, y down, z forward = world -z
    turn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = turn @ down
    T[:3, 3] = [0.02, -0.01, height_m]
    return T


@pytest.mark.parametrize("T", [SIM_T, _look_down_camera(0.6, 0.8)], ids=["sim-tilted", "overhead-turned"])
def test_plane_comes_back_at_its_height(T):
    depth = render_depth(lambda x, y: np.full_like(x, 0.021), K=SIM_K, T_cam_to_world=T)
    grid = depth_to_world_grid(depth, SIM_K, T, SPEC)
    known = np.isfinite(grid.z_m)
    assert known.mean() > 0.5
    np.testing.assert_allclose(grid.z_m[known], 0.021, atol=1e-5)


def test_ridge_heights_and_positions_come_back():
    height = ridge(np.deg2rad(35), height_m=0.03, width_m=0.012)
    grid = depth_to_world_grid(render_depth(height), SIM_K, SIM_T, SPEC)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-0.2, 0.2, 300), rng.uniform(-0.15, 0.15, 300)
    got = np.array([grid.height_at(a, b) for a, b in zip(x, y, strict=True)])
    ok = np.isfinite(got)
    assert ok.mean() > 0.9  # a few points lie in the fold's occlusion shadow
    # a cell averages the surface over 2.5 mm, so allow the height change across half a cell on the slopes
    assert np.median(np.abs(got[ok] - height(x[ok], y[ok]))) < 2e-4
    assert np.max(np.abs(got[ok] - height(x[ok], y[ok]))) < 4e-3


def test_missing_pixels_become_unknown_not_table():
    depth = render_depth(lambda x, y: np.full_like(x, 0.01))
    depth[150:250, 200:300] = np.nan  # a block the camera lost (IR absorbed, edge pixels)
    depth[100:120, 100:120] = 0.0  # Kinect reports missing as 0
    grid = depth_to_world_grid(depth, SIM_K, SIM_T, SPEC)
    # the world point of the block's centre pixel
    ray = SIM_T[:3, :3] @ np.linalg.inv(SIM_K) @ np.array([250.0, 200.0, 1.0])
    centre = SIM_T[:3, 3] + ray * (0.01 - SIM_T[2, 3]) / ray[2]
    assert np.isnan(grid.height_at(centre[0], centre[1]))
    known = np.isfinite(grid.z_m)
    np.testing.assert_allclose(grid.z_m[known], 0.01, atol=1e-5)




def test_grid_convention_rows_are_y_and_cols_are_x():
    grid = WorldGrid(np.zeros((40, 60), np.float32), (-0.1, 0.2), 5.0)
    x, y = grid.xy_of(10, 20)
    assert (float(x), float(y)) == pytest.approx((0.0, 0.25))
    row, col = grid.cell_of(0.0, 0.25)
    assert (float(row), float(col)) == pytest.approx((10, 20))
    assert np.isnan(grid.height_at(5.0, 5.0))


def test_patch_is_centred_oriented_and_fixed_size():
    spec = GridSpec((-0.2, 0.2), (-0.2, 0.2), resolution_mm=4.0)
    rows, cols = spec.shape
    gx, gy = np.meshgrid(-0.2 + 0.004 * np.arange(cols), -0.2 + 0.004 * np.arange(rows))
    grid = WorldGrid((0.1 * gx + 0.3 * gy + 0.05).astype(np.float32), (-0.2, -0.2), 4.0)
    patch = crop_patch(grid, (0.03, -0.02), size_m=0.11, pixels=48)
    assert patch.shape == (48, 48) and patch.dtype == np.float32
    step = 0.11 / 48
    off = (np.arange(48) - 23.5) * step
    expect = 0.1 * (0.03 + off[None, :]) + 0.3 * (-0.02 + off[:, None]) + 0.05
    np.testing.assert_allclose(patch, expect, atol=1e-5)
    edge = crop_patch(grid, (0.19, 0.0), pixels=32)
    assert np.isnan(edge[:, -1]).all() and np.isfinite(edge[:, 0]).all()  # beyond the grid: unknown
