"""What a real GelSight drifts by between its no-contact background frame and the frames of a grasp.

LED warm-up, auto-exposure and the gel's light guide heating change the picture without any touch: a
global brightness offset, a gain, a per-channel (per-LED) offset, and a change of the vignetting toward the
corners. A loose mount shifts the image by a pixel or two, and a compressed stream adds JPEG artefacts.
`apply_drift` draws any of these onto a frame; the simulator draws the photometric part, seeded, once per
iteration (`draw_drift`), so that sim datasets exercise the contact verdict the way a real rig does.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from clothcli.errors import RigConfigError


@dataclass(frozen=True)
class Drift:
    brightness: float = 0.0  # levels added to every channel
    gain: float = 1.0  # multiplies every channel
    led_rgb: tuple[float, float, float] = (0.0, 0.0, 0.0)  # levels added per channel (one LED colour each)
    vignetting: float = 0.0  # relative gain change at the image corners, growing with the squared radius
    noise_sigma: float = 0.0  # levels, independent per pixel and channel
    shift_px: tuple[float, float] = (0.0, 0.0)  # (x, y) image shift in the frame's pixels, sub-pixel allowed
    jpeg_quality: int | None = None  # compress and decode at this quality

    @property
    def photometric(self) -> bool:
        return bool(self.brightness or self.gain != 1.0 or any(self.led_rgb) or self.vignetting)


@dataclass(frozen=True)
class DriftMagnitudes:
    """Largest drift drawn per iteration (each draw is uniform in ±magnitude); a rig file's `sim.drift`."""

    brightness: float = 0.0  # levels
    gain: float = 0.0  # relative, e.g. 0.08 for ±8 %
    led: float = 0.0  # levels per channel
    vignetting: float = 0.0  # relative at the corners

    @classmethod
    def from_config(cls, raw: dict | None) -> DriftMagnitudes:
        raw = {} if raw is None else raw
        unknown = sorted(set(raw) - {"brightness", "gain", "led", "vignetting"}) if isinstance(raw, dict) else []
        if not isinstance(raw, dict):
            raise RigConfigError("sim.drift must be a mapping (brightness, gain, led, vignetting)")
        if unknown:
            raise RigConfigError(f"sim.drift: unknown keys {unknown} (brightness, gain, led, vignetting)")
        values = {}
        for key in ("brightness", "gain", "led", "vignetting"):
            value = raw.get(key, 0.0)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
                raise RigConfigError(f"sim.drift.{key}: expected a number >= 0, got {value!r}")
            values[key] = float(value)
        if values["gain"] >= 1.0 or values["vignetting"] >= 1.0:
            raise RigConfigError("sim.drift: gain and vignetting are fractions below 1 (0.08 is ±8 %)")
        return cls(**values)

    @property
    def any(self) -> bool:
        return bool(self.brightness or self.gain or self.led or self.vignetting)


def draw_drift(magnitudes: DriftMagnitudes, rng: np.random.Generator) -> Drift:
    """One iteration's photometric drift, uniform within the magnitudes."""
    u = rng.uniform(-1.0, 1.0, size=6)
    return Drift(brightness=float(u[0] * magnitudes.brightness), gain=float(1.0 + u[1] * magnitudes.gain),
                 led_rgb=tuple(float(v * magnitudes.led) for v in u[2:5]),
                 vignetting=float(u[5] * magnitudes.vignetting))


class FrameDrift:
    """One iteration's photometric drift made ready for many frames of one size (gain field precomputed)."""

    def __init__(self, drift: Drift, shape: tuple[int, int]):
        self.drift = drift
        field = gain_field(shape, drift)
        self.field_rgb = np.repeat(field[..., None], 3, axis=2)
        self.offset = tuple(float(v) + drift.brightness for v in drift.led_rgb) + (0.0,)

    def apply(self, frame_rgb: np.ndarray) -> np.ndarray:
        """uint8 RGB frame with the drift drawn on (saturating)."""
        lit = cv2.multiply(frame_rgb, self.field_rgb, dtype=cv2.CV_32F)
        return cv2.add(lit, self.offset, dtype=cv2.CV_8U)


def gain_field(shape: tuple[int, int], drift: Drift) -> np.ndarray:
    """(h, w) float32 multiplicative field: the global gain times the vignetting change (1 at the centre)."""
    h, w = shape
    x2 = ((np.arange(w, dtype=np.float32) - (w - 1) / 2) / (w / 2)) ** 2
    y2 = ((np.arange(h, dtype=np.float32) - (h - 1) / 2) / (h / 2)) ** 2
    r2 = y2[:, None] + x2[None, :]  # 2 at the corners
    return (np.float32(drift.gain) * (1.0 + np.float32(drift.vignetting / 2.0) * r2)).astype(np.float32)


def photometric_drift(image: np.ndarray, drift: Drift, field: np.ndarray | None = None) -> np.ndarray:
    """float32 image with the brightness, gain, LED and vignetting drift applied (not clipped)."""
    field = gain_field(image.shape[:2], drift) if field is None else field
    offset = np.asarray(drift.led_rgb, np.float32) + np.float32(drift.brightness)
    return image.astype(np.float32) * field[..., None] + offset


def apply_drift(image_rgb: np.ndarray, drift: Drift, rng: np.random.Generator | None = None) -> np.ndarray:
    """uint8 RGB frame = the shifted, photometrically drifted, noisy and (optionally) JPEG-coded image."""
    image = image_rgb.astype(np.float32)
    dx, dy = drift.shift_px
    if dx or dy:
        h, w = image.shape[:2]
        image = cv2.warpAffine(image, np.float32([[1, 0, dx], [0, 1, dy]]), (w, h), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_REPLICATE)
    if drift.photometric:
        image = photometric_drift(image, drift)
    if drift.noise_sigma:
        rng = rng if rng is not None else np.random.default_rng(0)
        image += rng.standard_normal(image.shape, dtype=np.float32) * np.float32(drift.noise_sigma)
    out = np.clip(np.rint(image, out=image), 0, 255, out=image).astype(np.uint8)
    if drift.jpeg_quality is not None:
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR),
                               [cv2.IMWRITE_JPEG_QUALITY, int(drift.jpeg_quality)])
        out = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    return out
