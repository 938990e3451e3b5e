"""The depth image in the world frame, `D_W = T_K2W · K⁻¹ · D` (the paper, Sec. III-C), on a regular table grid.

The camera looks at the table at a tilt, so its pixels land on the table unevenly; the grasp planner,
the wrinkle detector and the depth CNN's patch all want heights on a regular x-y grid instead. Each
valid pixel is back-projected to a world point and the points are averaged per grid cell; cells no
pixel reached but that have reached neighbours are filled from them (the pixel footprint at 1 m is
about 3 mm, so a fine grid has pinholes); everything else stays NaN ("unknown", e.g. hidden behind a
fold). Pure functions on numpy arrays.

Grid convention (used by every perception function): `z_m[row, col]` is the height at world
`x = origin_x_m + col · cell`, `y = origin_y_m + row · cell` (cell centres), so rows run along +y and
columns along +x; table surface at z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

DEFAULT_RESOLUTION_MM = 2.5


@dataclass(frozen=True)
class GridSpec:
    """Which part of the table to grid, and how finely. Ranges are world metres, inclusive of both ends."""

    x_range_m: tuple[float, float]
    y_range_m: tuple[float, float]
    resolution_mm: float = DEFAULT_RESOLUTION_MM

    @property
    def cell_m(self) -> float:
        return self.resolution_mm / 1000.0

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) = (y cells, x cells)."""
        nx = int(np.floor((self.x_range_m[1] - self.x_range_m[0]) / self.cell_m + 1e-9)) + 1
        ny = int(np.floor((self.y_range_m[1] - self.y_range_m[0]) / self.cell_m + 1e-9)) + 1
        return ny, nx

    @classmethod
    def from_workspace(cls, workspace: object, resolution_mm: float = DEFAULT_RESOLUTION_MM,
                       margin_m: float = 0.0) -> GridSpec:
        """The workspace box's x-y extent (a rig.config.Workspace or anything with x_m, y_m ranges)."""
        x0, x1 = workspace.x_m  # type: ignore[attr-defined]
        y0, y1 = workspace.y_m  # type: ignore[attr-defined]
        return cls((x0 - margin_m, x1 + margin_m), (y0 - margin_m, y1 + margin_m), resolution_mm)


@dataclass(frozen=True)
class WorldGrid:
    """Heights (m) above the table on a regular x-y grid; NaN where the camera saw nothing."""

    z_m: np.ndarray  # float32 (rows, cols); rows along +y, cols along +x
    origin_xy_m: tuple[float, float]  # world x, y of the centre of cell [0, 0]
    resolution_mm: float

    @property
    def cell_m(self) -> float:
        return self.resolution_mm / 1000.0

    @property
    def shape(self) -> tuple[int, int]:
        return self.z_m.shape  # type: ignore[return-value]

    def xy_of(self, row: np.ndarray | float, col: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """World x, y (m) of (fractional) cell coordinates."""
        return (self.origin_xy_m[0] + np.asarray(col, np.float64) * self.cell_m,
                self.origin_xy_m[1] + np.asarray(row, np.float64) * self.cell_m)

    def cell_of(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """Fractional (row, col) of world x, y; may fall outside the grid."""
        return ((np.asarray(y_m, np.float64) - self.origin_xy_m[1]) / self.cell_m,
                (np.asarray(x_m, np.float64) - self.origin_xy_m[0]) / self.cell_m)

    def height_at(self, x_m: float, y_m: float) -> float:
        """Height of the nearest cell (NaN outside the grid or where unknown)."""
        row, col = self.cell_of(x_m, y_m)
        r, c = int(np.rint(row)), int(np.rint(col))
        if not (0 <= r < self.shape[0] and 0 <= c < self.shape[1]):
            return float("nan")
        return float(self.z_m[r, c])


@lru_cache(maxsize=8)
def _world_rays(shape: tuple[int, int], k_bytes: bytes, r_bytes: bytes) -> np.ndarray:
    """R · K⁻¹ · [u, v, 1] per pixel, float32 (3, H·W): a world point is then depth · ray + t. Cached per camera."""
    K = np.frombuffer(k_bytes, np.float64).reshape(3, 3)
    R = np.frombuffer(r_bytes, np.float64).reshape(3, 3)
    h, w = shape
    v, u = np.mgrid[0:h, 0:w]
    pix = np.stack([u.ravel(), v.ravel(), np.ones(h * w)]).astype(np.float64)
    rays = (R @ np.linalg.inv(K) @ pix).astype(np.float32)
    rays.setflags(write=False)
    return rays


def _rays_for(shape: tuple[int, int], K: np.ndarray, T_cam_to_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    K64 = np.ascontiguousarray(K, np.float64).reshape(3, 3)
    T = np.asarray(T_cam_to_world, np.float64).reshape(4, 4)
    return _world_rays(shape, K64.tobytes(), np.ascontiguousarray(T[:3, :3]).tobytes()), T[:3, 3]


def depth_to_points(depth_m: np.ndarray, K: np.ndarray, T_cam_to_world: np.ndarray) -> np.ndarray:
    """World points (N, 3) of the valid pixels. `depth_m` is the range along the optical axis (z_cam)."""
    depth = np.asarray(depth_m, np.float32)
    rays, t = _rays_for(depth.shape, K, T_cam_to_world)
    flat = depth.ravel()
    valid = np.isfinite(flat) & (flat > 0)
    return (rays[:, valid] * flat[valid]).T + t.astype(np.float32)


def depth_to_world_grid(depth_m: np.ndarray, K: np.ndarray, T_cam_to_world: np.ndarray, grid_spec: GridSpec,
                        fill_radius_cells: int = 1) -> WorldGrid:
    """`D_W`: the camera's range image as table heights on `grid_spec`'s grid.

    depth_m: float (H, W), range along the optical axis in metres; NaN or <= 0 = missing pixel.
    K: (3, 3) intrinsics in pixels. T_cam_to_world: (4, 4) homogeneous camera-to-world transform, metres
    (camera axes as OpenCV: x right, y down, z forward). Cells are the mean height of the pixels that
    land in them; an empty cell with reached cells within `fill_radius_cells` gets their mean; the rest
    are NaN.
    """
    depth = np.asarray(depth_m, np.float32)
    if depth.ndim != 2:
        raise ValueError(f"depth_m must be (H, W), got {depth.shape}")
    rows, cols = grid_spec.shape
    cell = grid_spec.cell_m
    x0, y0 = grid_spec.x_range_m[0], grid_spec.y_range_m[0]
    rays, t = _rays_for(depth.shape, K, T_cam_to_world)
    d = depth.ravel()
    d = np.where(np.isfinite(d) & (d > 0), d, np.float32(1e6))  # missing pixels land far off the grid
    # fractional cell coordinates straight from the rays: (t + d·ray − origin) / cell
    col_f = d * (rays[0] / np.float32(cell)) + np.float32((t[0] - x0) / cell + 0.5)
    row_f = d * (rays[1] / np.float32(cell)) + np.float32((t[1] - y0) / cell + 0.5)
    inside = (col_f >= 0) & (col_f < cols) & (row_f >= 0) & (row_f < rows)
    flat = row_f[inside].astype(np.int64) * cols + col_f[inside].astype(np.int64)
    heights = d[inside] * rays[2][inside] + np.float32(t[2])
    sums = np.bincount(flat, weights=heights, minlength=rows * cols).reshape(rows, cols)
    counts = np.bincount(flat, minlength=rows * cols).reshape(rows, cols).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        z = sums / counts
    if fill_radius_cells > 0:
        size = (2 * fill_radius_cells + 1,) * 2
        near_sums = cv2.boxFilter(sums, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
        near_counts = cv2.boxFilter(counts, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)
        hole = (counts == 0) & (near_counts > 0.5)
        z[hole] = near_sums[hole] / near_counts[hole]
    return WorldGrid(z.astype(np.float32), (x0, y0), grid_spec.resolution_mm)


def filled_heights(grid: WorldGrid, sigma_cells: float = 4.0) -> np.ndarray:
    """The heights with unknown cells filled from the known ones around them (normalized blur).

    Filters (Laplacian, gradients) need a value everywhere; a hole filled with the table height (0)
    would put a fake cliff at every occlusion shadow, so holes take the local mean of what was seen.
    Cells with nothing known nearby get 0 (the table).
    """
    z = grid.z_m
    known = np.isfinite(z)
    if known.all():
        return z.astype(np.float32, copy=True)
    vals = np.where(known, z, 0.0).astype(np.float32)
    weight = known.astype(np.float32)
    blur_v = cv2.GaussianBlur(vals, (0, 0), sigma_cells)
    blur_w = cv2.GaussianBlur(weight, (0, 0), sigma_cells)
    with np.errstate(invalid="ignore", divide="ignore"):
        fill = np.where(blur_w > 1e-3, blur_v / np.maximum(blur_w, 1e-6), 0.0)
    return np.where(known, vals, fill).astype(np.float32)
