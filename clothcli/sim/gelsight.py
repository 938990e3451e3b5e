"""GelSight image formation: elastomer indentation (mm) → RGB change, from the real Taxim calibration.

Calibration data (the files shipped in the `taxim` package, loaded here; the renderer is our own):
- polycalib.npz: for each (slope-angle bin, slope-direction bin) a quadratic polynomial in the pixel position
  per colour channel, giving the intensity change caused by a surface of that normal at that pixel;
- dataPack.npz: the real no-contact frame f0 (and 48 ball presses, used by the fidelity test);
- gelmap.npy: the elastomer's dome (pixels of height), params.json: mm per pixel.
Where the files are absent an analytic three-light Lambertian model stands in.

The elastomer is soft: outside the contact it relaxes smoothly, which we model by taking the larger of the
contact indentation and a pyramid-blurred copy of it (the blur stands for the gel's spreading).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np

FULL_WIDTH, FULL_HEIGHT = 640, 480
DEFAULT_PIXMM = 0.0295  # mm per pixel of the real sensor at 640x480
GEL_SPREAD_SIGMAS_REL = (0.006, 0.015)  # gel relaxation blur, fraction of the image width
GEL_SPREAD_KEEP = (0.8, 0.5)  # how much of the indentation each blur level keeps


def taxim_calib_dir() -> Path | None:
    try:
        import taxim.calibration as calibration
    except ImportError:
        return None
    path = Path(calibration.CALIB_GELSIGHT)
    return path if (path / "polycalib.npz").exists() and (path / "dataPack.npz").exists() else None


@dataclass(frozen=True)
class Calibration:
    source: str  # "taxim" (real data) or "analytic"
    background_rgb: np.ndarray  # (480, 640, 3) float32, 0..255, the no-contact frame
    dome_mm: np.ndarray  # (480, 640) float32, elastomer surface relative to its top (<= 0)
    pixmm: float
    poly: np.ndarray | None  # (bins*bins, 6, 3) float32, RGB, or None for the analytic model
    bins: int


@lru_cache(maxsize=4)
def load_calibration(path: str | None = "auto") -> Calibration:
    """The real calibration from `path` (default: the installed taxim package), else the analytic model."""
    folder = taxim_calib_dir() if path == "auto" else (Path(path) if path else None)
    if folder is None or not (folder / "polycalib.npz").exists():
        return analytic_calibration()
    poly = np.load(folder / "polycalib.npz")
    bins = int(poly["bins"])
    # the file's channel names are swapped with respect to RGB (its frames are stored BGR)
    table = np.stack([poly["grad_b"], poly["grad_g"], poly["grad_r"]], axis=-1).astype(np.float32)
    with np.load(folder / "dataPack.npz", allow_pickle=False) as pack:
        f0_rgb = pack["f0"][..., ::-1].astype(np.float32)
    pixmm = DEFAULT_PIXMM
    params_path = folder / "params.json"
    if params_path.exists():
        pixmm = float(json.loads(params_path.read_text())["sensor"]["pixmm"])
    dome_px = np.load(folder / "gelmap.npy").astype(np.float32)
    dome_mm = (dome_px - dome_px.max()) * pixmm
    return Calibration("taxim", f0_rgb, dome_mm.astype(np.float32), pixmm, table.reshape(bins * bins, 6, 3), bins)


def analytic_calibration() -> Calibration:
    """Fallback optics: a smooth LED-lit background and a dome of the real sensor's size."""
    yy, xx = np.mgrid[0:FULL_HEIGHT, 0:FULL_WIDTH].astype(np.float32)
    u, v = (xx - FULL_WIDTH / 2) / FULL_WIDTH, (yy - FULL_HEIGHT / 2) / FULL_HEIGHT
    base = np.stack([140 + 30 * u, 133 - 25 * v, 130 - 30 * u + 20 * v], axis=-1)
    vignette = 1.0 - 0.35 * (u**2 + v**2)
    dome_mm = -1.4 * (u**2 + v**2) * 2.0
    return Calibration("analytic", (base * vignette[..., None]).astype(np.float32), dome_mm.astype(np.float32),
                       DEFAULT_PIXMM, None, 0)


# three coloured LEDs at 120° around the sensor, 30° elevation (GelSight's R, G, B side lights)
_LIGHTS = np.array([[math.cos(a) * math.cos(math.radians(30)), math.sin(a) * math.cos(math.radians(30)),
                     math.sin(math.radians(30))] for a in (0.0, 2 * math.pi / 3, 4 * math.pi / 3)], np.float32)
_LAMBERT_GAIN = 120.0


class OpticalModel:
    """Maps a gel indentation field to the intensity change of each pixel, at one render resolution."""

    def __init__(self, calibration: Calibration, width: int = FULL_WIDTH, height: int = FULL_HEIGHT):
        self.calibration, self.width, self.height = calibration, int(width), int(height)
        self.mm_per_px = calibration.pixmm * FULL_WIDTH / self.width
        size = (self.width, self.height)
        self.background_rgb = cv2.resize(calibration.background_rgb, size, interpolation=cv2.INTER_AREA)
        self.dome_mm = cv2.resize(calibration.dome_mm, size, interpolation=cv2.INTER_AREA)
        # polynomial features of every pixel, in the calibration's full-resolution pixel coordinates
        sx, sy = FULL_WIDTH / self.width, FULL_HEIGHT / self.height
        yy, xx = np.mgrid[0:self.height, 0:self.width].astype(np.float32)
        x, y = (xx.ravel() + 0.5) * sx - 0.5, (yy.ravel() + 0.5) * sy - 0.5
        self.features = np.stack([x * x, y * y, x * y, x, y, np.ones_like(x)], axis=1).astype(np.float32)
        if calibration.poly is not None:
            bins = calibration.bins
            self.mag_step = 0.5 * math.pi / (bins - 1)
            self.dir_step = 2.0 * math.pi / (bins - 1)
            flat_bin = int(math.floor(math.pi / self.dir_step))  # zero slope: magnitude 0, direction 0
            self.flat_rgb = np.einsum("nk,kc->nc", self.features, calibration.poly[flat_bin]).astype(np.float32)
        s = 3
        self._spread_sigmas = tuple(max(r * self.width / s, 0.5) for r in GEL_SPREAD_SIGMAS_REL)

    def gel_surface(self, indentation_mm: np.ndarray) -> np.ndarray:
        """The elastomer's displacement: the contact indentation plus its smooth relaxation around it."""
        h, w = indentation_mm.shape
        s = 3  # blur at a third of the resolution: the relaxation is smooth, so this costs nothing visible
        small = cv2.resize(indentation_mm, (max(w // s, 1), max(h // s, 1)), interpolation=cv2.INTER_AREA)
        relaxed = None
        for sigma, keep in zip(self._spread_sigmas, GEL_SPREAD_KEEP, strict=True):
            small = cv2.GaussianBlur(small, (0, 0), sigma)
            relaxed = keep * small if relaxed is None else np.maximum(relaxed, keep * small)
        surface = np.maximum(indentation_mm, cv2.resize(relaxed, (w, h), interpolation=cv2.INTER_LINEAR))
        return surface

    def slopes(self, surface_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Surface slope (dimensionless) along image rows and columns, central differences."""
        k = 1.0 / (8.0 * self.mm_per_px)
        d_col = cv2.Sobel(surface_mm, cv2.CV_32F, 1, 0, ksize=3, scale=k)
        d_row = cv2.Sobel(surface_mm, cv2.CV_32F, 0, 1, ksize=3, scale=k)
        return d_row, d_col

    def intensity_change(self, indentation_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(h, w, 3) float32 intensity change (0..255 units) that the indentation causes, and the gel surface."""
        surface = self.gel_surface(indentation_mm.astype(np.float32, copy=False))
        d_row, d_col = self.slopes(surface)
        if self.calibration.poly is None:
            return self._lambertian(d_row, d_col), surface
        magnitude, direction = cv2.cartToPolar(d_col, d_row)  # direction in [0, 2π)
        flat_mag = magnitude.ravel()
        active = np.flatnonzero(flat_mag > 2e-3)
        out = np.zeros((self.height * self.width, 3), np.float32)
        if active.size:
            bins = self.calibration.bins
            mag_idx = np.minimum(np.arctan(flat_mag[active]) * (1.0 / self.mag_step), bins - 1).astype(np.int32)
            angle = direction.ravel()[active]
            angle = np.where(angle > math.pi, angle - 2 * math.pi, angle)  # (-π, π]
            dir_idx = np.minimum((angle + math.pi) * (1.0 / self.dir_step), bins - 1).astype(np.int32)
            coeffs = self.calibration.poly[mag_idx * bins + dir_idx]  # (n, 6, 3)
            feats = self.features[active]
            value = np.einsum("nkc,nk->nc", coeffs, feats)
            out[active] = value - self.flat_rgb[active]
        return out.reshape(self.height, self.width, 3), surface

    def _lambertian(self, d_row: np.ndarray, d_col: np.ndarray) -> np.ndarray:
        norm = 1.0 / np.sqrt(1.0 + d_row**2 + d_col**2)
        normals = np.stack([-d_col * norm, -d_row * norm, norm], axis=-1)
        flat = _LIGHTS[:, 2]
        return (_LAMBERT_GAIN * (normals @ _LIGHTS.T - flat)).astype(np.float32)
