"""The garment lying on the table: a height field in the world frame (table at z = 0, metres) with folds.

Each grasp disturbs the cloth, so the scene is rebuilt for every iteration from a seeded generator: the
garment's outline and place stay, the wrinkles (height, width, direction, length, sharpness) are new.
Stiff cloth (long bending length) makes fewer, broader and lower folds; limp cloth more, narrower, higher.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from clothcli.sim.garments import Garment

CELL_M = 0.002  # height-field resolution
EXTENT_X_M = (-0.32, 0.32)
EXTENT_Y_M = (-0.27, 0.27)


@dataclass(frozen=True)
class Fold:
    centre_m: tuple[float, float]
    direction_rad: float  # along the ridge, world frame
    length_m: float
    height_m: float
    half_width_m: float  # Gaussian sigma of the cross profile
    sharpness: float  # exponent > 1 narrows the crest (limp, well-defined fold)

    def contribution(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        dx, dy = x_m - self.centre_m[0], y_m - self.centre_m[1]
        c, s = math.cos(self.direction_rad), math.sin(self.direction_rad)
        along, across = dx * c + dy * s, -dx * s + dy * c
        taper = np.clip(1.0 - (2.0 * along / self.length_m) ** 2, 0.0, 1.0) ** 0.6
        return self.height_m * taper * np.exp(-0.5 * (np.abs(across) / self.half_width_m) ** (2.0 / self.sharpness))


@dataclass(frozen=True)
class Scene:
    garment: Garment
    height_m: np.ndarray  # (ny, nx) float32, cloth top above the table; 0 on bare table
    mask: np.ndarray  # (ny, nx) bool, garment present
    folds: tuple[Fold, ...]
    x0_m: float = EXTENT_X_M[0]
    y0_m: float = EXTENT_Y_M[0]
    cell_m: float = CELL_M

    def height_at(self, x_m: np.ndarray | float, y_m: np.ndarray | float) -> np.ndarray:
        """Bilinear height at world points (0 outside the grid)."""
        gx = (np.asarray(x_m, dtype=np.float64) - self.x0_m) / self.cell_m
        gy = (np.asarray(y_m, dtype=np.float64) - self.y0_m) / self.cell_m
        ny, nx = self.height_m.shape
        inside = (gx >= 0) & (gx <= nx - 1) & (gy >= 0) & (gy <= ny - 1)
        gx, gy = np.clip(gx, 0, nx - 1.001), np.clip(gy, 0, ny - 1.001)
        ix, iy = gx.astype(np.int64), gy.astype(np.int64)
        fx, fy = gx - ix, gy - iy
        h = self.height_m
        value = ((1 - fx) * (1 - fy) * h[iy, ix] + fx * (1 - fy) * h[iy, ix + 1]
                 + (1 - fx) * fy * h[iy + 1, ix] + fx * fy * h[iy + 1, ix + 1])
        return np.where(inside, value, 0.0)

    def dominant_fold(self, x_m: float, y_m: float) -> Fold | None:
        """The fold that raises the cloth most at a point (None on flat cloth)."""
        best, best_h = None, 0.0
        for fold in self.folds:
            h = float(fold.contribution(np.array(x_m), np.array(y_m)))
            if h > best_h:
                best, best_h = fold, h
        return best


def garment_mask(garment: Garment, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
    """A rounded rectangle: the garment's outline on the table."""
    c, s = math.cos(garment.rotation_rad), math.sin(garment.rotation_rad)
    dx, dy = x_m - garment.centre_m[0], y_m - garment.centre_m[1]
    u, v = np.abs(dx * c + dy * s), np.abs(-dx * s + dy * c)
    half_l, half_w, r = garment.size_m[0] / 2, garment.size_m[1] / 2, 0.04
    qx, qy = np.maximum(u - (half_l - r), 0), np.maximum(v - (half_w - r), 0)
    return (u <= half_l) & (v <= half_w) & (qx**2 + qy**2 <= r**2)


def draw_folds(garment: Garment, rng: np.random.Generator) -> tuple[Fold, ...]:
    limp = float(np.clip(1.0 - garment.bending_mm / 40.0, 0.1, 0.9))
    n = int(rng.integers(3, 6) + round(4 * limp))
    c, s = math.cos(garment.rotation_rad), math.sin(garment.rotation_rad)
    folds = []
    for _ in range(n):
        u = rng.uniform(-0.5, 0.5) * (garment.size_m[0] - 0.07)
        v = rng.uniform(-0.5, 0.5) * (garment.size_m[1] - 0.07)
        centre = (garment.centre_m[0] + u * c - v * s, garment.centre_m[1] + u * s + v * c)
        half_width_m = garment.bending_mm * 1e-3 * rng.uniform(0.35, 1.0)
        height_m = float(np.clip(rng.lognormal(math.log(0.012 + 0.018 * limp), 0.5), 0.004, 0.05))
        height_m = max(height_m, garment.thickness_mm * 2e-3)
        folds.append(Fold(
            centre_m=(float(centre[0]), float(centre[1])),
            direction_rad=float(rng.uniform(0, math.pi)),
            length_m=float(rng.uniform(0.07, 0.26)),
            height_m=float(height_m),
            half_width_m=float(max(half_width_m, 0.003)),
            sharpness=float(rng.uniform(1.0, 1.0 + 1.2 * limp)),
        ))
    return tuple(folds)


def build_scene(garment: Garment, rng: np.random.Generator) -> Scene:
    xs = np.arange(EXTENT_X_M[0], EXTENT_X_M[1] + 1e-9, CELL_M)
    ys = np.arange(EXTENT_Y_M[0], EXTENT_Y_M[1] + 1e-9, CELL_M)
    x_m, y_m = np.meshgrid(xs, ys)
    mask = garment_mask(garment, x_m, y_m)
    folds = draw_folds(garment, rng)
    raised = np.zeros_like(x_m)
    for fold in folds:
        np.maximum(raised, fold.contribution(x_m, y_m), out=raised)
    # gentle undulation of the lying cloth (a few mm over ~10 cm)
    k = rng.normal(size=(3, 2)) * 30.0
    phase = rng.uniform(0, 2 * math.pi, size=3)
    undulation = sum(np.sin(k[i, 0] * x_m + k[i, 1] * y_m + phase[i]) for i in range(3)) * 0.0006 + 0.0018
    height = np.where(mask, garment.thickness_mm * 1e-3 + undulation + raised, 0.0).astype(np.float32)
    return Scene(garment=garment, height_m=height, mask=mask, folds=folds)
