"""Five simulated GelSight elastomers: background, LED gain, marker layout and noise differ, as the paper's did.

The paper changed the hand-made elastomer several times (it wore off), so its data mixes five sensors
with slightly different marker patterns and optics. Sensor 0 is the real calibrated sensor as it is; the
others perturb its background and lighting smoothly and print their own marker grid. A frame is
background + gain × optical change, darkened by the markers (which move with the gel's shear), plus noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from clothcli.sim.gelsight import FULL_WIDTH, OpticalModel

SENSOR_STREAM = 0x5E5
NOISE_BANK = 4
NOISE_MARGIN = 16


@dataclass(frozen=True)
class SensorSpec:
    index: int
    gain_rgb: tuple[float, float, float]
    marker_spacing_px: float  # at 640 px width
    marker_angle_rad: float
    marker_radius_px: float
    marker_darkness: float
    noise_sigma: float  # intensity levels (0..255)
    illumination_seed: int

    @property
    def sensor_id(self) -> str:
        return f"sim-gs-{self.index}"


def sensor_spec(index: int) -> SensorSpec:
    """Sensor `index` of the simulated set (0 = the calibrated sensor unchanged)."""
    rng = np.random.default_rng([SENSOR_STREAM, index])
    if index == 0:
        return SensorSpec(0, (1.0, 1.0, 1.0), 34.0, 0.0, 4.0, 0.5, 1.8, 0)
    return SensorSpec(
        index=index,
        gain_rgb=tuple(float(g) for g in rng.uniform(0.85, 1.15, size=3)),
        marker_spacing_px=float(rng.uniform(28, 40)),
        marker_angle_rad=float(rng.uniform(-0.06, 0.06)),
        marker_radius_px=float(rng.uniform(3.2, 5.0)),
        marker_darkness=float(rng.uniform(0.4, 0.6)),
        noise_sigma=float(rng.uniform(1.4, 2.6)),
        illumination_seed=int(rng.integers(2**31)),
    )


def choose_sensor(session_seed: int, n_sensors: int) -> int:
    return int(np.random.default_rng([SENSOR_STREAM, 7, session_seed]).integers(max(n_sensors, 1)))


class SimSensor:
    """One elastomer at one render resolution: renders indentation fields into uint8 RGB frames."""

    def __init__(self, spec: SensorSpec, optics: OpticalModel):
        self.spec, self.optics = spec, optics
        h, w = optics.height, optics.width
        self.scale = w / FULL_WIDTH
        background = optics.background_rgb.copy()
        if spec.index:
            rng = np.random.default_rng(spec.illumination_seed)
            coarse = rng.normal(0, 1, size=(4, 5, 3)).astype(np.float32)
            field = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
            background = background * (1.0 + 0.05 * field) * np.array(spec.gain_rgb, np.float32)
        self.background = background.astype(np.float32)
        self.gain = np.array(spec.gain_rgb, np.float32)
        self.markers = self._layout(h, w)
        r = spec.marker_radius_px * self.scale
        k = int(math.ceil(2.5 * r))
        yy, xx = np.mgrid[-k:k + 1, -k:k + 1].astype(np.float32)
        self.sprite = (spec.marker_darkness / (1.0 + np.exp((np.hypot(yy, xx) - r) * 2.0 / max(self.scale, 0.3))))
        self.sprite = (1.0 - self.sprite)[..., None].astype(np.float32)
        self.k = k
        noise_rng = np.random.default_rng([SENSOR_STREAM, 9, spec.index])
        self.noise_bank = (noise_rng.standard_normal((NOISE_BANK, h + NOISE_MARGIN, w + NOISE_MARGIN, 3),
                                                     dtype=np.float32) * spec.noise_sigma)

    def _layout(self, h: int, w: int) -> np.ndarray:
        """(n, 2) marker centres (row, col) in render pixels."""
        step = self.spec.marker_spacing_px * self.scale
        rows = np.arange(step / 2, h, step)
        cols = np.arange(step / 2, w, step)
        rr, cc = np.meshgrid(rows, cols, indexing="ij")
        c, s = math.cos(self.spec.marker_angle_rad), math.sin(self.spec.marker_angle_rad)
        r0, c0 = rr - h / 2, cc - w / 2
        pts = np.stack([c * r0 - s * c0 + h / 2, s * r0 + c * c0 + w / 2], axis=-1).reshape(-1, 2)
        keep = (pts[:, 0] > -2) & (pts[:, 0] < h + 2) & (pts[:, 1] > -2) & (pts[:, 1] < w + 2)
        return pts[keep]

    def marker_positions(self, surface_mm: np.ndarray | None, shear_dir: tuple[float, float],
                         shear_mm: float) -> np.ndarray:
        """Markers ride on the gel: drag along the shear where pressed, and bulge out of the press."""
        if surface_mm is None:
            return self.markers
        h, w = surface_mm.shape
        ri = np.clip(self.markers[:, 0].astype(int), 1, h - 2)
        ci = np.clip(self.markers[:, 1].astype(int), 1, w - 2)
        depth = surface_mm[ri, ci]
        peak = max(float(surface_mm.max()), 1e-6)
        weight = depth / peak
        px_per_mm = 1.0 / self.optics.mm_per_px
        drag = shear_mm * px_per_mm * weight
        slope_r = (surface_mm[ri + 1, ci] - surface_mm[ri - 1, ci]) * (0.5 * px_per_mm)
        slope_c = (surface_mm[ri, ci + 1] - surface_mm[ri, ci - 1]) * (0.5 * px_per_mm)
        bulge_px = -4.0 * self.scale  # gel pushed out of the pressed area, down its slope
        shift = np.stack([drag * shear_dir[0] + bulge_px * slope_r, drag * shear_dir[1] + bulge_px * slope_c], -1)
        return self.markers + shift

    def compose(self, change: np.ndarray | None, markers: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """background + gain × change, markers, noise → uint8 RGB."""
        img = self.background.copy() if change is None else self.background + change * self.gain
        h, w = img.shape[:2]
        k = self.k
        for r, c in np.rint(markers).astype(int):
            r0, r1, c0, c1 = r - k, r + k + 1, c - k, c + k + 1
            if r1 <= 0 or c1 <= 0 or r0 >= h or c0 >= w:
                continue
            sr0, sc0 = max(0, -r0), max(0, -c0)
            sr1, sc1 = self.sprite.shape[0] - max(0, r1 - h), self.sprite.shape[1] - max(0, c1 - w)
            img[max(r0, 0):min(r1, h), max(c0, 0):min(c1, w)] *= self.sprite[sr0:sr1, sc0:sc1]
        bank = int(rng.integers(NOISE_BANK))
        oy, ox = (int(v) for v in rng.integers(NOISE_MARGIN, size=2))
        img += self.noise_bank[bank, oy:oy + h, ox:ox + w]
        np.clip(img, 0, 255, out=img)
        return img.astype(np.uint8)

    def blank(self, rng: np.random.Generator) -> np.ndarray:
        return self.compose(None, self.markers, rng)

    def render(self, indentation_mm: np.ndarray, shear_dir: tuple[float, float], shear_mm: float,
               rng: np.random.Generator) -> np.ndarray:
        if not indentation_mm.any():
            return self.blank(rng)
        change, surface = self.optics.intensity_change(indentation_mm)
        return self.compose(change, self.marker_positions(surface, shear_dir, shear_mm), rng)
