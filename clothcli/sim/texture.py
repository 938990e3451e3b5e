"""Fabric surface relief under the sensor: a height field (mm) per texture family, plus loose fibres.

The structure (weave, wales, loops, holes, grain) comes from the garment's Texture; the irregularities
come from the iteration's generator, because each grasp lands on a different spot of the garment.
All patterns are normalised to unit standard deviation and scaled by the garment's amplitude, so what the
sensor sees differs by geometry only (period, shape, orientation, depth, fuzz), never by a constant.
Gaps between the yarns (a loosely woven cloth's open area) sink the pattern's lowest points below the
press, so the gel touches nothing there; wool's crimped fibres lie in curls, not straight.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from clothcli.sim.garments import Texture

CRIMP_WAVE = 0.35  # curl amplitude of a fully crimped fibre, as a share of its half length
GAP_DEPTH_MM = 0.25  # how far below the yarn tops a gap between yarns lies (deeper than the press reaches)


def band_noise(rng: np.random.Generator, shape: tuple[int, int], scale_px: float) -> np.ndarray:
    """Unit-std isotropic noise with features about `scale_px` across (difference of Gaussians)."""
    h, w = shape
    step = max(1, int(scale_px / 3))  # draw coarse noise at a lower resolution: same look, less work
    small = rng.standard_normal((h // step + 2, w // step + 2), dtype=np.float32)
    s = max(scale_px / step, 0.6)
    dog = cv2.GaussianBlur(small, (0, 0), 0.35 * s) - cv2.GaussianBlur(small, (0, 0), 0.9 * s)
    if step > 1:
        dog = cv2.resize(dog, ((w // step + 2) * step, (h // step + 2) * step), interpolation=cv2.INTER_CUBIC)
    dog = dog[:h, :w]
    return dog / (dog.std() + 1e-9)


def fibre_noise(rng: np.random.Generator, shape: tuple[int, int], length_px: float, angle_rad: float,
                crimp: float = 0.0) -> np.ndarray:
    """Unit-std streaks `length_px` long along `angle_rad`: loose fibres lying on the fabric; crimped fibres
    (`crimp` → 1, wool) wave across their length in about two curls."""
    h, w = shape
    white = rng.standard_normal((h, w), dtype=np.float32)
    k = max(int(length_px) | 1, 3)
    kernel = np.zeros((k, k), np.float32)
    c = k // 2
    t = np.linspace(-1.0, 1.0, 24)
    wave = CRIMP_WAVE * crimp * np.sin(2.0 * math.pi * t * 2.0)
    ca, sa = math.cos(angle_rad), math.sin(angle_rad)
    pts = np.stack([c + c * (t * ca - wave * sa), c + c * (t * sa + wave * ca)], axis=1)
    cv2.polylines(kernel, [np.rint(pts).astype(np.int32)], False, 1.0, 1)
    streaks = cv2.filter2D(white, -1, kernel / kernel.sum())
    return streaks / (streaks.std() + 1e-9)


def _structure(tex: Texture, u: np.ndarray, v: np.ndarray, rng: np.random.Generator, mm_per_px: float) -> np.ndarray:
    p = tex.period_mm
    k = 2 * math.pi / p
    shape = u.shape
    fam = tex.family
    if fam == "plain":
        return np.cos(k * u) * np.cos(k * v) + 0.35 * (np.abs(np.cos(0.5 * k * u)) + np.abs(np.cos(0.5 * k * v)))
    if fam == "twill":
        slope = 1.0 + 2.0 * tex.aspect
        return np.cos(k * (u + slope * v) / slope) + 0.3 * np.cos(k * v)
    if fam == "basket":
        return np.tanh(3 * np.cos(0.5 * k * u)) * np.tanh(3 * np.cos(0.5 * k * v)) + 0.3 * np.cos(2 * k * u)
    if fam == "rib":
        wale = np.maximum(np.cos(k * u), 0.0) ** (0.3 + tex.aspect)
        return wale + 0.15 * band_noise(rng, shape, 0.15 / mm_per_px)
    if fam == "knit":
        row = v / (0.7 * p)
        chevron = np.abs((row - np.floor(row)) - 0.5)
        return np.cos(k * u + 4.0 * chevron * np.sign(np.sin(k * u))) * np.cos(0.5 * k * u) ** 2
    if fam == "net":
        cu, cv_ = np.mod(u, p) - p / 2, np.mod(v, p) - p / 2
        hole = (cu**2 + cv_**2) < (tex.aspect * p / 2) ** 2
        return np.where(hole, -3.0, 0.3 * np.cos(2 * k * u) * np.cos(2 * k * v))
    if fam == "leather":
        return -np.abs(band_noise(rng, shape, p / mm_per_px)) + 0.3 * band_noise(rng, shape, 0.3 * p / mm_per_px)
    if fam == "satin":
        return 0.6 * np.cos(k * v) + 0.4 * band_noise(rng, shape, 3 * p / mm_per_px)
    if fam == "crepe":
        return band_noise(rng, shape, p / mm_per_px) + 0.5 * np.abs(band_noise(rng, shape, 0.5 * p / mm_per_px))
    if fam == "pile":
        return band_noise(rng, shape, max(p / mm_per_px, 1.0))
    if fam == "fleece":
        return np.maximum(band_noise(rng, shape, p / mm_per_px), -0.5)
    if fam == "hairy":
        return fibre_noise(rng, shape, 2.5 * p / mm_per_px, tex.orientation_rad)
    raise ValueError(f"unknown texture family {fam!r}")


def surface_relief(tex: Texture, shape: tuple[int, int], mm_per_px: float, angle_rad: float,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(relief_mm, fuzz_mm): the fabric's structure and its loose fibres, in sensor pixels.

    `angle_rad` is the warp direction in the sensor image; a random phase places the patch on the garment.
    """
    h, w = shape
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    x_mm, y_mm = xx * mm_per_px, yy * mm_per_px
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    du, dv = rng.uniform(0, 10 * tex.period_mm, size=2)
    u = c * x_mm + s * y_mm + du
    v = -s * x_mm + c * y_mm + dv
    # yarn irregularity: the garment's own wobble of the threads
    wobble = tex.irregularity * tex.period_mm * band_noise(rng, shape, 1.5 * tex.period_mm / mm_per_px)
    pattern = _structure(tex, u + wobble, v - wobble, rng, mm_per_px).astype(np.float32)
    pattern = (pattern - pattern.mean()) / (pattern.std() + 1e-9)
    relief = (tex.amplitude_mm * pattern).astype(np.float32)
    if tex.openness > 1e-3:  # the lowest points of the weave are the gaps between its yarns
        cut = float(np.quantile(pattern[::4, ::4], min(tex.openness, 0.5)))
        relief -= np.where(pattern < cut, GAP_DEPTH_MM, 0.0).astype(np.float32)
    fibre_angle = angle_rad + float(rng.normal(0, 0.8))
    fuzz = np.abs(fibre_noise(rng, shape, tex.fibre_mm / mm_per_px, fibre_angle, tex.crimp)) * tex.fuzz_mm
    return relief, fuzz.astype(np.float32)
