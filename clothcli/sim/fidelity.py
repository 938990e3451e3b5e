"""Fidelity to the real sensor: render each real ball press of a taxim pack and compare it with the real frame.

Each pack (`taxim_packs.py`) holds real frames of a ball pressed into the gel, with the annotated contact
centre and radius. `render_press(sensor, i)` renders press i from that annotation alone: the ball is pressed
until the gel, solved as an elastic layer (`gel.py`), touches it over the annotated radius; the sensor's
calibration turns the gel surface into colour. The comparison uses the issue's plain detector on both
frames: |frame - f0| summed over RGB above a threshold (60 and 30 levels), largest blob, its area-equivalent
radius; plus the mean change per colour channel inside the annotated contact (signed, frame - f0, and its
magnitude |frame - f0|), and the mean absolute error in the ring r..2r around it against that of drawing
nothing (f0).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from clothcli.sim.gelsight import FULL_HEIGHT, FULL_WIDTH, OpticalModel, load_calibration
from clothcli.sim.taxim_packs import BallPresses, load_ball_presses

# The calibration ball of each pack, mm. GelSight: Taxim's 4 mm ball; the slopes the calibration reads in its
# 48 presses follow a sphere of 67 ± 1 px = 2.0 mm at 0.0295 mm/px (README). Mini: the pack does not say;
# the radius is fitted to its presses under its own calibration (README, "Fidelity").
BALL_RADIUS_MM = {"gelsight": 2.0, "gelsight_mini": 2.8}
BLOB_THRESHOLDS = (60.0, 30.0)  # |frame - f0| summed over RGB, levels: the plain detector
CONTACT_SEARCH_STEPS = 30  # most steps of the press-depth search (it usually needs 5 to 10)
RADIUS_TOLERANCE_PX = 0.1  # the rendered contact's radius matches the annotation to this (640-px units)


@lru_cache(maxsize=2)
def _optics(sensor: str) -> OpticalModel:
    return OpticalModel(load_calibration(sensor), FULL_WIDTH, FULL_HEIGHT)


def distance_mm(optics: OpticalModel, centre_px: np.ndarray) -> np.ndarray:
    """(h, w) float32 distance of each render pixel from `centre_px` (640x480 pixels), mm."""
    scale = optics.width / FULL_WIDTH
    dx = (np.arange(optics.width, dtype=np.float32) - np.float32(centre_px[0] * scale)) ** 2
    dy = (np.arange(optics.height, dtype=np.float32) - np.float32(centre_px[1] * scale)) ** 2
    return np.sqrt(dy[:, None] + dx[None, :]) * np.float32(optics.mm_per_px)


def ball_penetration(rho_mm: np.ndarray, radius_mm: float, depth_mm: float) -> np.ndarray:
    """How deep a ball of `radius_mm` pressed `depth_mm` into the gel reaches below its undeformed surface,
    at distances `rho_mm` from its axis."""
    sag = radius_mm - np.sqrt(np.maximum(radius_mm**2 - rho_mm**2, 0.0))
    return np.where(rho_mm < radius_mm, np.maximum(depth_mm - sag, 0.0), 0.0).astype(np.float32)


def contact_radius_px(optics: OpticalModel, penetration_mm: np.ndarray) -> tuple[float, np.ndarray]:
    """(area-equivalent radius of the region where the gel touches the object, 640-px units; the gel surface)."""
    surface = optics.gel_surface(penetration_mm)
    touching = (penetration_mm > 0.0) & (penetration_mm >= surface - 1e-6)
    return math.sqrt(float(touching.sum()) / math.pi) * FULL_WIDTH / optics.width, surface


def press_depth_for_radius(optics: OpticalModel, centre_px: np.ndarray, radius_px: float,
                           ball_radius_mm: float) -> float:
    """The press depth (mm) at which the modelled contact reaches `radius_px`: the contact grows with the
    depth, so a bracketed root search (Illinois' regula falsi) finds it to RADIUS_TOLERANCE_PX."""
    rho_mm = distance_mm(optics, centre_px)

    def miss(depth: float) -> float:
        reached, _ = contact_radius_px(optics, ball_penetration(rho_mm, ball_radius_mm, depth))
        return reached - radius_px

    lo, hi = 0.0, 2.0 * ball_radius_mm
    f_lo, f_hi = -radius_px, miss(hi)
    if f_hi <= 0.0:  # the annotation is wider than the ball can touch: press it as deep as it goes
        return hi
    side = 0
    for _ in range(CONTACT_SEARCH_STEPS):
        depth = hi - f_hi * (hi - lo) / (f_hi - f_lo)
        f = miss(depth)
        if abs(f) <= RADIUS_TOLERANCE_PX:
            return depth
        if f > 0.0:
            hi, f_hi = depth, f
            if side == 1:
                f_lo *= 0.5
            side = 1
        else:
            lo, f_lo = depth, f
            if side == -1:
                f_hi *= 0.5
            side = -1
    return depth


def render_press_surface(sensor: str, i: int) -> tuple[np.ndarray, np.ndarray, float]:
    """(ball penetration, gel surface, both (480, 640) mm; press depth mm) of press i of `sensor`'s pack,
    from its annotation."""
    presses = _presses(sensor)
    optics = _optics(sensor)
    radius_mm = BALL_RADIUS_MM[sensor]
    depth = press_depth_for_radius(optics, presses.centres_px[i], float(presses.radii_px[i]), radius_mm)
    penetration = ball_penetration(distance_mm(optics, presses.centres_px[i]), radius_mm, depth)
    _, surface = contact_radius_px(optics, penetration)
    return penetration, surface, depth


def render_press(sensor: str, i: int) -> np.ndarray:
    """The uint8 RGB frame (480, 640, 3) of press i of the taxim pack `sensor` ("gelsight" or "gelsight_mini"),
    rendered from its annotated centre and radius on that sensor's calibration (no noise, no markers)."""
    penetration, surface, _ = render_press_surface(sensor, i)
    optics = _optics(sensor)
    change = optics.intensity_change_of_surface(surface, optics.in_contact(penetration, surface))
    return np.clip(np.rint(optics.background_rgb + change), 0, 255).astype(np.uint8)


def _presses(sensor: str) -> BallPresses:
    presses = load_ball_presses(sensor)
    if presses is None:
        raise FileNotFoundError("the taxim package's calibration data is not installed (pip install taxim)")
    return presses


def blob_radius_px(frame_rgb: np.ndarray, background_rgb: np.ndarray, threshold: float) -> float:
    """The issue's plain detector: area-equivalent radius of the largest blob of sum_RGB |frame - f0| > threshold."""
    diff = np.abs(frame_rgb.astype(np.int16) - background_rgb.astype(np.int16)).sum(axis=2)
    n, _, stats, _ = cv2.connectedComponentsWithStats((diff > threshold).astype(np.uint8))
    if n <= 1:
        return 0.0
    return math.sqrt(float(stats[1:, cv2.CC_STAT_AREA].max()) / math.pi)


@dataclass(frozen=True)
class PressComparison:
    blob_radius_px: tuple[tuple[float, float], ...]  # per threshold: (rendered, real)
    change_rgb: tuple[np.ndarray, np.ndarray]  # mean |frame - f0| per channel inside the annotated contact
    signed_change_rgb: tuple[np.ndarray, np.ndarray]  # mean (frame - f0) per channel there
    ring_mae: float  # mean |rendered - real| over r < ρ <= 2r, all channels
    ring_mae_nothing: float  # the same for f0 in place of the rendering


def compare_press(sensor: str, i: int) -> tuple[PressComparison, np.ndarray]:
    presses = _presses(sensor)
    ours = render_press(sensor, i)
    real, f0 = presses.frames_rgb[i], presses.background_rgb
    rho = distance_mm(_optics(sensor), presses.centres_px[i]) / np.float32(_optics(sensor).mm_per_px)
    r = presses.radii_px[i]
    disc, ring = rho <= r, (rho > r) & (rho <= 2 * r)
    o, re, b = (x.astype(np.float32) for x in (ours, real, f0))
    comparison = PressComparison(
        blob_radius_px=tuple((blob_radius_px(ours, f0, t), blob_radius_px(real, f0, t)) for t in BLOB_THRESHOLDS),
        change_rgb=(np.abs(o - b)[disc].mean(axis=0), np.abs(re - b)[disc].mean(axis=0)),
        signed_change_rgb=((o - b)[disc].mean(axis=0), (re - b)[disc].mean(axis=0)),
        ring_mae=float(np.abs(o - re)[ring].mean()),
        ring_mae_nothing=float(np.abs(b - re)[ring].mean()),
    )
    return comparison, ours


CHANGE_GOAL = 0.15  # issue 12: the mean change inside the contact within 15 % of the real one, per channel


@dataclass(frozen=True)
class FidelityFigures:
    sensor: str
    presses: int
    radius_error: tuple[float, ...]  # per threshold: median over presses of rendered / real blob radius - 1
    change_rgb: tuple[np.ndarray, np.ndarray]  # mean |change| per channel inside the contact (rendered, real)
    signed_change_rgb: tuple[np.ndarray, np.ndarray]  # mean signed change per channel (rendered, real)
    signed_spread_rgb: np.ndarray  # standard error over the presses of the real mean signed change, per channel
    ring_mae: float  # mean over presses
    ring_mae_nothing: float

    @property
    def ring_ratio(self) -> float:
        return self.ring_mae / self.ring_mae_nothing

    @property
    def change_error_rgb(self) -> np.ndarray:
        """Per channel: mean rendered |change| / mean real |change| - 1, inside the contact."""
        return self.change_rgb[0] / self.change_rgb[1] - 1.0

    @property
    def signed_within_spread(self) -> np.ndarray:
        """Per channel: whether 15 % of the real signed mean is below what the presses themselves reproduce (the
        standard error of that mean over the presses): the goal is then held to 15 % of the mean magnitude."""
        return CHANGE_GOAL * np.abs(self.signed_change_rgb[1]) < self.signed_spread_rgb

    @property
    def signed_ratio_error_rgb(self) -> np.ndarray:
        """Per channel: rendered / real mean signed change - 1, inside the contact."""
        return self.signed_change_rgb[0] / self.signed_change_rgb[1] - 1.0

    @property
    def signed_error_rgb(self) -> np.ndarray:
        """Per channel: `signed_ratio_error_rgb`, or where `signed_within_spread` the difference of the signed
        means over the real mean magnitude; the goal is |error| <= CHANGE_GOAL."""
        ours, real = self.signed_change_rgb
        return np.where(self.signed_within_spread, (ours - real) / self.change_rgb[1], self.signed_ratio_error_rgb)

    def lines(self) -> list[str]:
        radius = ", ".join(f"at {t:g}: {e:+.1%}" for t, e in zip(BLOB_THRESHOLDS, self.radius_error, strict=True))
        change = ", ".join(f"{c} {e:+.1%}" for c, e in zip("RGB", self.change_error_rgb, strict=True))
        ours, real = self.signed_change_rgb
        columns = zip("RGB", ours, real, self.signed_ratio_error_rgb, self.signed_error_rgb, self.signed_within_spread,
                      strict=True)
        signed = ", ".join(f"{c} {a:+.2f} vs {b:+.2f} ({e:+.1%}" + (f"; {m:+.1%} of |change|)" if w else ")")
                           for c, a, b, e, m, w in columns)
        spread = ", ".join(f"{c} {v:.2f}" for c, v in zip("RGB", self.signed_spread_rgb, strict=True))
        return [f"{self.sensor}, {self.presses} real presses at 640x480:",
                f"  blob radius, median rendered/real - 1: {radius} (goal within ±5 %)",
                f"  mean signed change inside the contact, rendered vs real: {signed} (goal within ±15 %)",
                f"    (standard error of the real mean over the presses: {spread} levels; where 15 % of the real mean "
                f"is below it, also against 15 % of |change|)",
                f"  mean |change| inside the contact, rendered/real - 1: {change} (goal within ±15 %)",
                f"  ring r..2r MAE {self.ring_mae:.2f} vs drawing nothing {self.ring_mae_nothing:.2f}: "
                f"{self.ring_ratio:.2f} (goal <= 0.50)"]


def fidelity_figures(sensor: str, indices: range | list[int] | None = None) -> FidelityFigures:
    presses = _presses(sensor)
    indices = range(len(presses)) if indices is None else indices
    results = [compare_press(sensor, i)[0] for i in indices]
    radius_error = tuple(float(np.median([r.blob_radius_px[k][0] / max(r.blob_radius_px[k][1], 1e-9) for r in results]))
                         - 1.0 for k in range(len(BLOB_THRESHOLDS)))

    def mean_pair(field: str) -> tuple[np.ndarray, np.ndarray]:
        return tuple(np.mean([getattr(r, field)[k] for r in results], axis=0) for k in (0, 1))

    real_signed = np.array([r.signed_change_rgb[1] for r in results])
    spread = real_signed.std(axis=0, ddof=1) / np.sqrt(len(results)) if len(results) > 1 else np.zeros(3)
    return FidelityFigures(sensor, len(results), radius_error, mean_pair("change_rgb"), mean_pair("signed_change_rgb"),
                           spread, float(np.mean([r.ring_mae for r in results])),
                           float(np.mean([r.ring_mae_nothing for r in results])))
