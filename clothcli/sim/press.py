"""The doubled fold pressed into the elastomer: per-frame indentation (mm) from the closure force.

Geometry in the sensor image: columns run along the fold, rows up/down; the fingertips are below the
image, the fold's crest crosses it `engagement` mm above them, rounded with the bend of the doubled fabric
(thicker, softer cloth bends wider). Above the crest there is no cloth. The other finger is curved, so
the contact starts in a band and spreads as the force (press depth) grows; thick cloth spreads it more.
The fabric relief imprints less sharply the more compliant the fabric is, and loose fibres touch first
and are flattened as the press deepens. Everything here is geometry: no label enters.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from clothcli.sim.garments import Garment
from clothcli.sim.physics import GripOutcome
from clothcli.sim.texture import surface_relief

PAD_BOTTOM_MM = 1.0  # the image's lower edge above the fingertips
MAX_PRESS_MM = 1.0  # elastomer indentation at 20 N
FUZZ_FLATTEN_MM = 0.25  # fibres are pressed flat over this much press depth
NO_CLOTH = -10.0


def press_depth_mm(force_n: float) -> float:
    return MAX_PRESS_MM * (max(force_n, 0.0) / 20.0) ** (2.0 / 3.0)


@dataclass
class PressGeometry:
    static_mm: np.ndarray  # shape of the pressed fold relative to the deepest point (<= 0; NO_CLOTH off cloth)
    relief_mm: np.ndarray  # fabric relief as imprinted (compliance-blurred)
    fuzz_mm: np.ndarray  # loose fibres
    shear_dir: tuple[float, float]  # unit (row, col) direction the cloth is drawn in the image
    shear_gain_mm: float  # marker drag at the force limit

    def indentation(self, force_n: float) -> np.ndarray:
        p = press_depth_mm(force_n)
        if p <= 0.0:
            return np.zeros_like(self.static_mm)
        fuzz_scale = math.exp(-p / FUZZ_FLATTEN_MM)
        depth = self.static_mm + self.relief_mm + (p + 0.0)
        depth += self.fuzz_mm * fuzz_scale
        return np.maximum(depth, 0.0, out=depth)


def build_press(garment: Garment, outcome: GripOutcome, dome_mm: np.ndarray, mm_per_px: float,
                rng: np.random.Generator) -> PressGeometry:
    h, w = dome_mm.shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    y_mm = (h - 1 - yy) * mm_per_px + PAD_BOTTOM_MM  # height above the fingertips
    x_mm = (xx - w / 2) * mm_per_px
    tilt = float(rng.normal(0.0, 0.08))
    crest_mm = outcome.engagement_mm + tilt * x_mm
    below_crest = crest_mm - y_mm  # > 0 where there is cloth
    bend_mm = 2.0 * garment.thickness_mm * (1.0 + garment.compliance) + 0.4
    crest_drop = np.where(below_crest < bend_mm,
                          bend_mm - np.sqrt(np.maximum(bend_mm**2 - (bend_mm - np.maximum(below_crest, 0)) ** 2, 0)),
                          0.0)
    spread = 1.0 + 1.5 * min(garment.thickness_mm, 3.0) * garment.compliance  # thick soft cloth fills the gaps
    r_rows_mm = (8.0 + 4.0 * garment.thickness_mm) * spread
    r_cols_mm = 30.0 * spread
    centre_y = float(np.clip(outcome.engagement_mm * 0.55, 3.0, 12.0) + rng.normal(0, 1.0))
    centre_x = float(rng.normal(0, 1.5))
    bowl = -((y_mm - centre_y) ** 2) / (2 * r_rows_mm) - ((x_mm - centre_x) ** 2) / (2 * r_cols_mm)
    static = 0.45 * dome_mm / spread + bowl - crest_drop
    static = np.where(below_crest > 0, static - static.max(), NO_CLOTH).astype(np.float32)

    warp_in_sensor = garment.rotation_rad + garment.texture.orientation_rad - outcome.fold_direction_rad
    relief, fuzz = surface_relief(garment.texture, (h, w), mm_per_px, warp_in_sensor, rng)
    sigma_px = (0.012 + 0.045 * garment.compliance) / mm_per_px
    relief = cv2.GaussianBlur(relief, (0, 0), sigma_px) * (1.0 - 0.45 * garment.compliance)
    drawn = float(rng.uniform(-0.3, 0.3))
    shear_dir = (math.cos(drawn), math.sin(drawn))  # mostly along the rows: the fold is drawn in
    shear_gain = (0.05 + 0.25 * garment.stretch) * (3.0 if outcome.kind == "slip" else 1.0)
    return PressGeometry(static, relief.astype(np.float32), fuzz, shear_dir, shear_gain)
