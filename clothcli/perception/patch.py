"""The depth patch the depth CNN sees: 11 cm × 11 cm of `D_W` centred on the grip point (the paper, Sec. IV-B).

Resampled (bilinear) to a fixed pixel size whatever the grid's resolution, so patches from the simulated
rig, a real Kinect and the imported ICRA18 data are interchangeable. Rows along +y, columns along +x
(the grid convention); outside the grid or where unknown: NaN.
"""

from __future__ import annotations

import cv2
import numpy as np

from clothcli.perception.world_frame import WorldGrid

PATCH_SIZE_M = 0.11
PATCH_PIXELS = 64


def crop_patch(grid: WorldGrid, point_xy_m: tuple[float, float] | np.ndarray, size_m: float = PATCH_SIZE_M,
               pixels: int = PATCH_PIXELS) -> np.ndarray:
    """float32 (pixels, pixels): heights (m) on a square of side `size_m` centred on `point_xy_m`."""
    if pixels <= 0 or size_m <= 0:
        raise ValueError("a patch needs a positive size and pixel count")
    step_m = size_m / pixels
    offsets = (np.arange(pixels, dtype=np.float64) - (pixels - 1) / 2.0) * step_m
    rows, _ = grid.cell_of(0.0, float(point_xy_m[1]) + offsets)
    _, cols = grid.cell_of(float(point_xy_m[0]) + offsets, 0.0)
    map_x = np.broadcast_to(cols[None, :], (pixels, pixels)).astype(np.float32)
    map_y = np.broadcast_to(rows[:, None], (pixels, pixels)).astype(np.float32)
    z = np.ascontiguousarray(grid.z_m, np.float32)
    return cv2.remap(z, map_x, map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                     borderValue=float("nan"))
