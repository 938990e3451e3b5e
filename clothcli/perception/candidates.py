"""Wrinkle candidates: where to grip (the paper, Sec. III-C).

A wrinkle stands above its surroundings, so the Laplacian of `D_W` is strongly negative along its top
and positive along its foot, where it meets the flat cloth. The paper takes the high-derivative points
of the Laplacian over three pyramid levels, so that narrow and wide wrinkles are both found, and picks
one of them at random. Here each level's |Laplacian| (in metres of the level's own pixels, which is the
scale-normalized Laplacian) is thresholded at a few times its own noise level and thinned to local
maxima, separately for tops (−) and feet (+), so the candidates are points along the wrinkles rather
than every pixel of them. `kinds="both"` (the default) is the paper's set: tops and feet, good and poor
grips, which is what a learned grip policy must tell apart; `kinds="tops"` keeps only wrinkle tops.
Candidates are kept only on the garment (cells clearly above the table) and inside the reachable box,
and those closer than `min_separation_m` are merged (the strongest stays). Each carries its world x, y,
the height z of the wrinkle top nearby (max of D_W within 6 mm), the wrinkle direction and the yaw.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from clothcli.perception.grip import gradient_orientation, gripper_yaw_rad, wrap_half_turn
from clothcli.perception.world_frame import WorldGrid, filled_heights

N_LEVELS = 3


@dataclass(frozen=True)
class Candidates:
    """N grip candidates, strongest first. World frame, metres and radians."""

    x_m: np.ndarray  # float64 (N,)
    y_m: np.ndarray
    z_m: np.ndarray  # wrinkle-top height at the point (max of D_W nearby)
    wrinkle_direction_rad: np.ndarray  # the direction the wrinkle runs, [-π/2, π/2)
    yaw_rad: np.ndarray  # the gripper yaw perpendicular to it, [-π/2, π/2)
    strength_m: np.ndarray  # |Laplacian| at its level, metres
    level: np.ndarray  # int (N,): pyramid level that found it (0 = finest)
    top: np.ndarray | None = None  # bool (N,): a wrinkle top (−Laplacian); False: a wrinkle's foot (+)

    def __len__(self) -> int:
        return int(self.x_m.shape[0])

    def points_m(self) -> np.ndarray:
        """(N, 3) world points, as stored in an iteration file's depth/candidates_m."""
        return np.stack([self.x_m, self.y_m, self.z_m], axis=1) if len(self) else np.zeros((0, 3))

    def take(self, keep: np.ndarray) -> Candidates:
        values = {f: getattr(self, f) for f in self.__dataclass_fields__}
        return Candidates(**{f: None if v is None else np.asarray(v)[keep] for f, v in values.items()})

    @classmethod
    def empty(cls) -> Candidates:
        z = np.zeros(0)
        return cls(z, z, z, z, z, z, np.zeros(0, np.int64), np.zeros(0, bool))


@dataclass(frozen=True)
class CandidateParams:
    """Tuning of the detector; the defaults suit a Kinect-2-like camera about 1 m above the table."""

    levels: int = N_LEVELS
    kinds: str = "both"  # "both": wrinkle tops and feet (the paper's high-derivative points); "tops"
    garment_min_height_m: float = 0.003  # a cell above this (and not a speck) is garment, not table
    min_strength_m: float = 0.0008  # absolute floor on −Laplacian (metres at the level's pixels)
    noise_factor: float = 4.0  # ... and at least this many robust noise sigmas of the level
    nms_radius_cells: int = 2  # local-maximum window at each level
    min_separation_m: float = 0.008  # merge candidates closer than this
    orientation_window_m: float = 0.012
    min_coherence: float = 0.5  # drop points without one clear direction (corners, blobs): no good yaw there
    max_candidates: int = 400


def _garment_mask(z: np.ndarray, known: np.ndarray, min_height_m: float) -> np.ndarray:
    mask = (known & (z > min_height_m)).astype(np.uint8)
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (5, 5))
    return cv2.morphologyEx(mask, cv2.MORPH_OPEN, kernel).astype(bool)


def _level_maxima(level_z: np.ndarray, params: CandidateParams,
                  on_garment: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(rows, cols, strength, is_top) of the |Laplacian| local maxima of one pyramid level."""
    lap = cv2.Laplacian(level_z, cv2.CV_32F, ksize=3)
    values = lap[on_garment]
    empty = np.zeros(0, np.int64)
    if values.size == 0:
        return empty, empty, np.zeros(0, np.float32), np.zeros(0, bool)
    median = float(np.median(values))
    spread = params.noise_factor * 1.4826 * float(np.median(np.abs(values - median)))
    size = 2 * params.nms_radius_cells + 1
    kernel = np.ones((size, size), np.uint8)
    out = []
    for sign in (-1.0, 1.0) if params.kinds == "both" else (-1.0,):
        strength = sign * lap  # −1: tops (ridges), +1: feet
        threshold = max(params.min_strength_m, sign * median + spread)
        peak = (strength >= cv2.dilate(strength, kernel)) & (strength > threshold) & on_garment
        rows, cols = np.nonzero(peak)
        out.append((rows, cols, strength[rows, cols], np.full(rows.shape, sign < 0)))
    return tuple(np.concatenate(parts) for parts in zip(*out, strict=True))  # type: ignore[return-value]


def _in_reach(x: np.ndarray, y: np.ndarray, reach_xy_m: tuple[tuple[float, float], tuple[float, float]] | None,
              margin_m: float) -> np.ndarray:
    if reach_xy_m is None:
        return np.ones(x.shape, bool)
    (x0, x1), (y0, y1) = reach_xy_m
    return (x >= x0 + margin_m) & (x <= x1 - margin_m) & (y >= y0 + margin_m) & (y <= y1 - margin_m)


def _merge_close(order: np.ndarray, x: np.ndarray, y: np.ndarray, separation_m: float,
                 limit: int) -> np.ndarray:
    """Greedy non-maximum suppression: strongest first, drop any point within `separation_m` of a kept one."""
    if order.size == 0:
        return order
    # one per half-separation square first (cheap), then exact distances on what is left
    keys = np.stack([np.floor(x[order] / (separation_m / 2)), np.floor(y[order] / (separation_m / 2))], axis=1)
    _, first = np.unique(keys, axis=0, return_index=True)
    order = order[np.sort(first)][: 8 * limit]
    px, py = x[order], y[order]
    close = (px[:, None] - px[None, :]) ** 2 + (py[:, None] - py[None, :]) ** 2 < separation_m**2
    keep = np.ones(order.size, bool)
    for i in range(order.size):
        if keep[i]:
            keep[i + 1:] &= ~close[i, i + 1:]
    return order[keep][:limit]


def wrinkle_candidates(grid: WorldGrid,
                       reach_xy_m: tuple[tuple[float, float], tuple[float, float]] | None = None,
                       margin_m: float = 0.0, params: CandidateParams | None = None) -> Candidates:
    """Grip candidates on the wrinkles of `grid`, strongest first.

    reach_xy_m: ((x_min, x_max), (y_min, y_max)) the gripper may go to (e.g. the rig's workspace box);
    candidates within `margin_m` of its border are dropped, so an edge wrinkle is skipped, not refused.
    """
    p = params or CandidateParams()
    known = np.isfinite(grid.z_m)
    z0 = filled_heights(grid)
    garment = _garment_mask(z0, known, p.garment_min_height_m)
    if not garment.any():
        return Candidates.empty()
    top_z = cv2.dilate(z0, np.ones((5, 5), np.uint8))
    level_z = cv2.GaussianBlur(z0, (0, 0), 1.0)
    level_mask = garment
    rows_all, cols_all, strength_all, level_all, across_all, top_all = [], [], [], [], [], []
    for level in range(p.levels):
        if level > 0:
            level_z = cv2.pyrDown(level_z)
            level_mask = cv2.resize(level_mask.astype(np.uint8), (level_z.shape[1], level_z.shape[0]),
                                    interpolation=cv2.INTER_NEAREST).astype(bool)
        rows, cols, strength, is_top = _level_maxima(level_z, p, level_mask)
        if rows.size == 0:
            continue
        sigma = max(p.orientation_window_m / (grid.cell_m * 2**level) / 2.0, 1.0)
        across, coherence = gradient_orientation(level_z, sigma)
        clear = coherence[rows, cols] >= p.min_coherence  # one clear direction: a wrinkle, not a corner
        rows, cols, strength, is_top = rows[clear], cols[clear], strength[clear], is_top[clear]
        scale = 2**level
        rows_all.append(np.minimum(rows * scale + (scale - 1) // 2, grid.shape[0] - 1))
        cols_all.append(np.minimum(cols * scale + (scale - 1) // 2, grid.shape[1] - 1))
        strength_all.append(strength)
        level_all.append(np.full(rows.shape, level, np.int64))
        across_all.append(across[rows, cols])
        top_all.append(is_top)
    if not rows_all:
        return Candidates.empty()
    rows, cols = np.concatenate(rows_all), np.concatenate(cols_all)
    strength, level = np.concatenate(strength_all).astype(np.float64), np.concatenate(level_all)
    x, y = grid.xy_of(rows, cols)
    keep = garment[rows, cols] & _in_reach(x, y, reach_xy_m, margin_m)
    idx = np.flatnonzero(keep)
    order = idx[np.argsort(-strength[idx], kind="stable")]
    chosen = _merge_close(order, x, y, p.min_separation_m, p.max_candidates)
    direction = wrap_half_turn(np.concatenate(across_all)[chosen] + np.pi / 2)
    return Candidates(
        x_m=x[chosen], y_m=y[chosen], z_m=top_z[rows[chosen], cols[chosen]].astype(np.float64),
        wrinkle_direction_rad=np.asarray(direction, np.float64),
        yaw_rad=np.asarray(gripper_yaw_rad(direction), np.float64),
        strength_m=strength[chosen], level=level[chosen], top=np.concatenate(top_all)[chosen],
    )
