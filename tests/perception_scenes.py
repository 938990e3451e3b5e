"""Analytic scenes for the perception tests and the candidate benchmark: height fields with known answers.

`render_depth` ray-casts a height field into a depth image (range along the optical axis), the inverse
of what perception does, so a transform test can check that the known heights come back.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

HeightFn = Callable[[np.ndarray, np.ndarray], np.ndarray]

# the default rig's camera (hardware/sim.yaml): Kinect-2-like, about 1 m above the table, tilted 23.5°
SIM_K = np.array([[365.0, 0.0, 256.0], [0.0, 365.0, 212.0], [0.0, 0.0, 1.0]])
SIM_T = np.array([
    [1.0, 0.0, 0.0, 0.0],
    [0.0, -0.917060, 0.398749, -0.434812],
    [0.0, -0.398749, -0.917060, 1.0],
    [0.0, 0.0, 0.0, 1.0],
])
SIM_SHAPE = (424, 512)


def render_depth(height: HeightFn, K: np.ndarray = SIM_K, T_cam_to_world: np.ndarray = SIM_T,
                 shape: tuple[int, int] = SIM_SHAPE, iterations: int = 40) -> np.ndarray:
    """Depth image (H, W) float32 of the surface z = height(x, y); NaN where a ray misses the table."""
    h, w = shape
    v, u = np.mgrid[0:h, 0:w]
    rays = T_cam_to_world[:3, :3] @ np.linalg.inv(K) @ np.stack([u.ravel(), v.ravel(), np.ones(h * w)])
    origin = T_cam_to_world[:3, 3]
    depth = (0.0 - origin[2]) / rays[2]  # the table plane first, then fixed-point onto the surface
    for _ in range(iterations):
        points = origin[:, None] + depth * rays
        depth = (height(points[0], points[1]) - origin[2]) / rays[2]
    depth = depth.reshape(h, w)
    return np.where(depth > 0, depth, np.nan).astype(np.float32)


def ridge(angle_rad: float, height_m: float = 0.03, width_m: float = 0.008, offset_m: float = 0.0,
          base_m: float = 0.004, half_size_m: tuple[float, float] = (0.25, 0.2)) -> HeightFn:
    """A garment (flat, `base_m` thick) with one Gaussian wrinkle running at `angle_rad` from +x."""
    normal = np.array([-np.sin(angle_rad), np.cos(angle_rad)])

    def height(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        across = normal[0] * x + normal[1] * y - offset_m
        on_garment = (np.abs(x) < half_size_m[0]) & (np.abs(y) < half_size_m[1])
        return np.where(on_garment, base_m + height_m * np.exp(-(across**2) / (2 * width_m**2)), 0.0)

    return height


def distance_to_line(x: np.ndarray, y: np.ndarray, angle_rad: float, offset_m: float = 0.0) -> np.ndarray:
    return np.abs(-np.sin(angle_rad) * x + np.cos(angle_rad) * y - offset_m)
