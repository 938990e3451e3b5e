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
NOISE_SHIFTS = 1 << 18  # distinct noise frames per sensor (the chance of a repeat in an iteration is ~1e-3)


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
        return sensor_id("gelsight", self.index)


SENSOR_ID_PREFIX = {"gelsight": "sim-gs", "gelsight_mini": "sim-gsmini"}


def sensor_id(model: str, index: int) -> str:
    """The id of simulated elastomer `index` on the `model` sensor (GelSight: sim-gs-N, as before)."""
    return f"{SENSOR_ID_PREFIX[model]}-{index}"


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
    """One elastomer at one render resolution: renders indentation fields into uint8 RGB frames.

    Everything that does not change with the press is made once here: the marked background (the blank
    frame without noise), this sensor's colour table (its LED gains baked in) and a pool of sensor noise.
    A frame then costs the look-ups in the rows the press touches, the markers there, and one saturating add.
    """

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
        self.table = optics.colour_table(spec.gain_rgb)
        gain = np.asarray(spec.gain_rgb, np.float32)
        self.contact_rgb = None if optics.contact_rgb is None else optics.contact_rgb * gain
        self.markers = self._layout(h, w)
        r = spec.marker_radius_px * self.scale
        k = int(math.ceil(2.5 * r))
        yy, xx = np.mgrid[-k:k + 1, -k:k + 1].astype(np.float32)
        dark = spec.marker_darkness / (1.0 + np.exp((np.hypot(yy, xx) - r) * 2.0 / max(self.scale, 0.3)))
        self.sprite = (1.0 - dark).astype(np.float32)
        self.k = k
        self.sprite3 = np.repeat(self.sprite[..., None], 3, axis=2)
        self.blank_rgb = self.background.copy()
        self._stamp_markers(self.blank_rgb, self.markers, 0)
        noise_rng = np.random.default_rng([SENSOR_STREAM, 9, spec.index])
        self.noise_pool = noise_rng.standard_normal(h * w * 3 + 3 * NOISE_SHIFTS, dtype=np.float32) * spec.noise_sigma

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

    def _stamp_markers(self, image: np.ndarray, markers: np.ndarray, r0: int) -> None:
        """Darken `image` (rows r0… of the frame, (n, w, 3) float32) in place by the printed dots at `markers`."""
        n, w = image.shape[:2]
        k, size = self.k, self.sprite.shape[0]
        for r, c in np.rint(markers).astype(int):
            top, left = r - k - r0, c - k
            if top + size <= 0 or left + size <= 0 or top >= n or left >= w:
                continue
            sr0, sc0 = max(0, -top), max(0, -left)
            sr1, sc1 = size - max(0, top + size - n), size - max(0, left + size - w)
            image[top + sr0:top + sr1, left + sc0:left + sc1] *= self.sprite3[sr0:sr1, sc0:sc1]

    def _noise(self, rng: np.random.Generator) -> np.ndarray:
        """A frame of sensor noise: a seeded shift into the pool (NOISE_SHIFTS of them, so frames do not repeat)."""
        h, w = self.optics.height, self.optics.width
        offset = 3 * int(rng.integers(NOISE_SHIFTS))
        return self.noise_pool[offset:offset + h * w * 3].reshape(h, w, 3)

    def blank(self, rng: np.random.Generator, reflectance: np.ndarray | None = None) -> np.ndarray:
        """The no-contact frame; seen through a deposit on the gel where `reflectance` (h, w, 3) is given."""
        base = self.blank_rgb if reflectance is None else self.blank_rgb * reflectance
        return cv2.add(base, self._noise(rng), dtype=cv2.CV_8U)

    def render(self, indentation_mm: np.ndarray, shear_dir: tuple[float, float], shear_mm: float,
               rng: np.random.Generator, reflectance: np.ndarray | None = None) -> np.ndarray:
        """background + gain × optical change, darkened by the (moved) markers and by any deposit on the gel
        (`reflectance`, `press.Smudge`), plus noise → uint8 RGB."""
        if not indentation_mm.any():
            return self.blank(rng, reflectance)
        optics = self.optics
        indentation_mm = indentation_mm.astype(np.float32, copy=False)
        surface = optics.gel_surface(indentation_mm)
        r0, r1 = optics.active_rows(surface)
        noise = self._noise(rng)
        frame = np.empty((optics.height, optics.width, 3), np.uint8)
        base = self.blank_rgb if reflectance is None else self.blank_rgb * reflectance
        cv2.add(base[:r0], noise[:r0], dst=frame[:r0], dtype=cv2.CV_8U)
        cv2.add(base[r1:], noise[r1:], dst=frame[r1:], dtype=cv2.CV_8U)
        if r1 > r0:
            scratch = optics._scratch()
            packed = optics.packed_change(surface, (r0, r1), self.table)
            change = scratch["change"][:r1 - r0]
            cv2.cvtColor(packed.view(np.uint8), cv2.COLOR_RGBA2RGB, dst=change.view(np.uint8))
            lit = scratch["lit"][:r1 - r0]
            cv2.add(self.background[r0:r1], change, dst=lit, dtype=cv2.CV_32F)
            if self.contact_rgb is not None:
                contact = optics.in_contact(indentation_mm[r0:r1], surface[r0:r1])
                optics.add_contact_change(lit, contact, r0, self.contact_rgb)
            self._stamp_markers(lit, self.marker_positions(surface, shear_dir, shear_mm), r0)
            if reflectance is not None:
                np.multiply(lit, reflectance[r0:r1], out=lit)
            cv2.add(lit, noise[r0:r1], dst=frame[r0:r1], dtype=cv2.CV_8U)
        return frame
