"""The doubled fold pressed into the elastomer: per-frame indentation (mm) from the closure force.

Geometry in the sensor image: columns run along the fold, rows up/down; the fingertips are below the
image, the fold's crest crosses it `engagement` mm above them, rounded with the bend of the doubled fabric
(thicker, softer cloth bends wider). Above the crest there is no cloth. The other finger is curved, so
the contact starts in a band and spreads as the force (press depth) grows; thick cloth spreads it more.
The fabric relief imprints less sharply the more compliant the fabric is, and loose fibres touch first
and are flattened as the press deepens. Everything here is geometry: no label enters.

A poor grip is drawn as the real sensor would show it: cloth on part of the pad only (partial coverage), a
hem or seam's ridge that takes the press (the texture shows along it only), a creeping fold whose relief is
smeared along its slide, and a smudge on the gel (a deposit that fills the relief, presses as a blob and dulls
what the gel shows under it; `Smudge`).
A light grip needs nothing here: the gel simply gets a small share of the force (see world.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from clothcli.sim.garments import Garment
from clothcli.sim.physics import PARTIAL_BELOW, GripOutcome
from clothcli.sim.texture import surface_relief

PAD_BOTTOM_MM = 1.0  # the image's lower edge above the fingertips
MAX_PRESS_MM = 1.0  # elastomer indentation at 20 N
FUZZ_FLATTEN_MM = 0.25  # fibres are pressed flat over this much press depth
NO_CLOTH = -10.0
SEAM_SIGMA_MM = 1.5  # half width of a seam's ridge under the gel
SMUDGE_HIDES_SHARE = 1.0 - PARTIAL_BELOW  # a smudge over this share of the contact makes a grip poor, as bare pad does


@dataclass(frozen=True)
class Smudge:
    """A deposit on the gel (dust, skin oil, a worn patch of the coating): where it sits, how big, how thick, and
    how much of the LEDs' light it takes from what the gel reflects under it.

    Why the opacity: a deposit sits on the reflective coating, so the camera sees the gel there through it in
    every frame, the no-contact background included; subtracting the background leaves the press's change
    dulled by the same factor. Under a smudge the imprint is faint and, the relief being filled, smooth.
    """

    centre_rc: tuple[float, float]  # (row, col) as fractions of the image
    radius_mm: float
    thickness_mm: float
    opacity: float = 0.0  # share of the light lost at the deposit's centre (0: clear, 1: opaque)

    def cover(self, shape: tuple[int, int], mm_per_px: float) -> np.ndarray:
        """(h, w) float32 in 0..1: how much of each pixel the deposit covers (flat-topped, soft-edged)."""
        h, w = shape
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        r_px = self.radius_mm / mm_per_px
        d2 = ((yy - self.centre_rc[0] * h) ** 2 + (xx - self.centre_rc[1] * w) ** 2) / (r_px * r_px)
        return np.exp(-0.5 * d2 ** 2).astype(np.float32)

    def reflectance(self, shape: tuple[int, int], mm_per_px: float) -> np.ndarray:
        """(h, w, 3) float32: the share of the gel's light that reaches the camera through the deposit."""
        return np.repeat((1.0 - self.opacity * self.cover(shape, mm_per_px))[..., None], 3, axis=2)

    def hidden_share(self, contact: np.ndarray, mm_per_px: float) -> float:
        """The share of `contact` (h, w bool: where the cloth presses the gel) that the deposit covers."""
        touched = int(np.count_nonzero(contact))
        if touched == 0:
            return 0.0
        under = self.cover(contact.shape, mm_per_px) > 0.5
        return float(np.count_nonzero(under & contact) / touched)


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
                rng: np.random.Generator, smudge: Smudge | None = None) -> PressGeometry:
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
    # thick soft cloth fills the gaps, and so does a lofty layer's air
    spread = 1.0 + 1.5 * min(garment.thickness_mm, 3.0) * garment.compliance + 0.5 * garment.loft
    r_rows_mm = (8.0 + 4.0 * garment.thickness_mm) * spread
    r_cols_mm = 30.0 * spread
    centre_y = float(np.clip(outcome.engagement_mm * 0.55, 3.0, 12.0) + rng.normal(0, 1.0))
    centre_x = float(rng.normal(0, 1.5))
    bowl = -((y_mm - centre_y) ** 2) / (2 * r_rows_mm) - ((x_mm - centre_x) ** 2) / (2 * r_cols_mm)
    static = 0.45 * dome_mm / spread + bowl - crest_drop
    if outcome.seam is not None:  # the seam allowance's ridge, a line across the image at the seam's angle
        offset_mm, angle, height_mm = outcome.seam
        across = (y_mm - (outcome.engagement_mm - abs(offset_mm))) * math.cos(angle) - x_mm * math.sin(angle)
        static = static + height_mm * np.exp(-0.5 * (across / SEAM_SIGMA_MM) ** 2)
    cloth = below_crest > 0
    lo_mm, hi_mm = outcome.coverage_mm
    cloth &= (x_mm >= lo_mm) & (x_mm <= hi_mm)  # the fold's end or the garment's edge inside the pad
    if not cloth.any():
        cloth = below_crest > 0
    static = np.where(cloth, static - static[cloth].max(), NO_CLOTH).astype(np.float32)

    warp_in_sensor = garment.rotation_rad + garment.texture.orientation_rad - outcome.fold_direction_rad
    relief, fuzz = surface_relief(garment.texture, (h, w), mm_per_px, warp_in_sensor, rng)
    sigma_px = (0.012 + 0.045 * garment.compliance + 0.03 * garment.loft) / mm_per_px
    relief = cv2.GaussianBlur(relief, (0, 0), sigma_px) * (1.0 - 0.45 * garment.compliance)
    drawn = float(rng.uniform(-0.3, 0.3))
    shear_dir = (math.cos(drawn), math.sin(drawn))  # mostly along the rows: the fold is drawn in
    if outcome.creep_mm > 0.0:  # the imprint forms while the fold slides out along the rows: smeared
        relief = smear(relief, outcome.creep_mm / mm_per_px, shear_dir)
        fuzz = smear(fuzz, outcome.creep_mm / mm_per_px, shear_dir)
    shear_gain = (0.05 + 0.25 * garment.stretch) * (3.0 if outcome.kind == "slip" else 1.0) + 0.5 * outcome.creep_mm
    if smudge is not None:
        relief, static = apply_smudge(smudge, relief, static, mm_per_px)
    return PressGeometry(static, relief.astype(np.float32), fuzz, shear_dir, shear_gain)


def smear(field: np.ndarray, length_px: float, direction_rc: tuple[float, float]) -> np.ndarray:
    """The average of `field` shifted along `direction_rc` over `length_px`: a relief imprinted while sliding."""
    k = int(min(max(round(length_px), 1), 255)) | 1
    if k < 3:
        return field
    kernel = np.zeros((k, k), np.float32)
    c = k // 2
    dr, dc = direction_rc
    cv2.line(kernel, (int(round(c - c * dc)), int(round(c - c * dr))), (int(round(c + c * dc)), int(round(c + c * dr))),
             1.0, 1)
    return cv2.filter2D(field, -1, kernel / kernel.sum())


def apply_smudge(smudge: Smudge, relief: np.ndarray, static: np.ndarray, mm_per_px: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The deposit fills the fabric's relief under it and presses into the gel as a smooth blob."""
    blob = smudge.cover(relief.shape, mm_per_px)
    on_cloth = static > NO_CLOTH / 2
    return relief * (1.0 - blob), np.where(on_cloth, static + smudge.thickness_mm * blob, static)
