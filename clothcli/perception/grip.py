"""Wrinkle direction and the gripper yaw perpendicular to it (the paper, Sec. III-C).

The paper takes the planar direction from the height gradient, `arctan(∂D_W/∂y / ∂D_W/∂x)`. At the top
of a wrinkle, where the grip goes, the gradient itself vanishes and its two slopes point opposite ways,
so the gradient is averaged as an orientation (the structure tensor: doubled angles, so opposite slopes
agree) over a small window. That orientation is the direction ACROSS the wrinkle; the wrinkle runs
perpendicular to it, and the fingers must close across it, i.e. along the gradient orientation.

Yaw convention (rig.protocols): 0 = fingers close along world +x. A parallel gripper is symmetric, so
yaws are reported in [-π/2, π/2).
"""

from __future__ import annotations

import cv2
import numpy as np

from clothcli.perception.world_frame import WorldGrid, filled_heights

DEFAULT_WINDOW_M = 0.012


def wrap_half_turn(angle_rad: np.ndarray | float) -> np.ndarray | float:
    """An undirected angle into [-π/2, π/2)."""
    return (np.asarray(angle_rad) + np.pi / 2) % np.pi - np.pi / 2


def gradient_orientation(z_m: np.ndarray, sigma_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Per cell: the dominant gradient orientation (rad, [-π/2, π/2)) and its coherence (0..1).

    `z_m` is a filled height image with rows along +y (world grid convention), so ∂/∂row is ∂/∂y.
    Coherence near 1 means one clear direction (a wrinkle); near 0 a flat or isotropic area.
    """
    z = np.asarray(z_m, np.float32)
    gx = cv2.Sobel(z, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(z, cv2.CV_32F, 0, 1, ksize=3)
    tensor = cv2.GaussianBlur(cv2.merge([gx * gx, gy * gy, gx * gy]), (0, 0), sigma_cells)
    jxx, jyy, jxy = tensor[..., 0], tensor[..., 1], tensor[..., 2]
    orientation = 0.5 * np.arctan2(2.0 * jxy, jxx - jyy)  # already in [-π/2, π/2]
    trace = jxx + jyy
    with np.errstate(invalid="ignore", divide="ignore"):
        coherence = np.where(trace > 1e-12, np.sqrt((jxx - jyy) ** 2 + 4 * jxy**2) / trace, 0.0)
    return orientation.astype(np.float32), coherence.astype(np.float32)


def wrinkle_direction_rad(grid: WorldGrid, point_xy_m: tuple[float, float],
                          window_m: float = DEFAULT_WINDOW_M) -> float:
    """The direction (rad, [-π/2, π/2), from +x) along which the wrinkle at `point_xy_m` runs."""
    row, col = grid.cell_of(point_xy_m[0], point_xy_m[1])
    r, c = int(np.rint(row)), int(np.rint(col))
    if not (0 <= r < grid.shape[0] and 0 <= c < grid.shape[1]):
        raise ValueError(f"point {point_xy_m} lies outside the grid")
    half = max(int(np.ceil(1.5 * window_m / grid.cell_m)), 3)
    r0, r1 = max(r - half, 0), min(r + half + 1, grid.shape[0])
    c0, c1 = max(c - half, 0), min(c + half + 1, grid.shape[1])
    z = filled_heights(grid)[r0:r1, c0:c1]
    across, _ = gradient_orientation(z, sigma_cells=max(window_m / grid.cell_m / 2.0, 1.0))
    return float(wrap_half_turn(across[r - r0, c - c0] + np.pi / 2))


def gripper_yaw_rad(wrinkle_direction: np.ndarray | float) -> np.ndarray | float:
    """The gripper yaw perpendicular to a wrinkle running along `wrinkle_direction` (fingers close across it)."""
    return wrap_half_turn(np.asarray(wrinkle_direction) + np.pi / 2)

