"""Fidelity to the real sensor: render the calibration's 48 ball presses and compare them with the real frames.

The calibration pack holds real GelSight frames of a 4 mm ball pressed at 48 places, with the annotated
contact centre and radius. We render each press from its annotated geometry alone, then recover the
contact circle from our image and from the real one with the same detector, and measure the intensity
error inside the contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from clothcli.sim.gelsight import FULL_WIDTH, OpticalModel, taxim_calib_dir

BALL_RADIUS_MM = 2.0  # the calibration ball (4 mm diameter)
DIFF_THRESHOLD = 20.0  # intensity levels that count as changed (above the real sensor's shadow halo)


@dataclass(frozen=True)
class BallPresses:
    frames_rgb: np.ndarray  # (n, 480, 640, 3) uint8, real
    background_rgb: np.ndarray  # (480, 640, 3) uint8, real f0
    centres_px: np.ndarray  # (n, 2) x, y at 640x480
    radii_px: np.ndarray  # (n,)


def load_ball_presses() -> BallPresses | None:
    folder = taxim_calib_dir()
    if folder is None:
        return None
    with np.load(folder / "dataPack.npz") as pack:
        return BallPresses(pack["imgs"][..., ::-1].copy(), pack["f0"][..., ::-1].copy(),
                           pack["touch_center"].astype(np.float64), pack["touch_radius"].astype(np.float64))


def ball_indentation(optics: OpticalModel, centre_px: np.ndarray, radius_px: float) -> np.ndarray:
    """The ball pressed until its contact circle has the annotated radius (full-resolution pixels in)."""
    scale = optics.width / FULL_WIDTH
    yy, xx = np.mgrid[0:optics.height, 0:optics.width].astype(np.float32)
    rho_mm = np.hypot(xx - centre_px[0] * scale, yy - centre_px[1] * scale) * optics.mm_per_px
    r_mm = min(radius_px * optics.calibration.pixmm, BALL_RADIUS_MM * 0.999)
    depth_mm = BALL_RADIUS_MM - math.sqrt(BALL_RADIUS_MM**2 - r_mm**2)
    sag = BALL_RADIUS_MM - np.sqrt(np.maximum(BALL_RADIUS_MM**2 - rho_mm**2, 0.0))
    return np.maximum(depth_mm - sag, 0.0).astype(np.float32)


def contact_circle(frame_rgb: np.ndarray, background_rgb: np.ndarray) -> tuple[float, float, float]:
    """(x, y, radius) in the frame's pixels of the largest changed blob, by area-equivalent radius."""
    diff = np.abs(frame_rgb.astype(np.float32) - background_rgb.astype(np.float32)).mean(axis=2)
    diff = cv2.GaussianBlur(diff, (0, 0), 2.0)
    mask = (diff > DIFF_THRESHOLD).astype(np.uint8)
    n, labels, stats, centroids = cv2.connectedComponentsWithStats(mask)
    if n <= 1:
        return math.nan, math.nan, 0.0
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    area = float(stats[best, cv2.CC_STAT_AREA])
    return float(centroids[best, 0]), float(centroids[best, 1]), math.sqrt(area / math.pi)


@dataclass(frozen=True)
class PressComparison:
    centre_error_px: float  # between the circles recovered from ours and from the real frame
    radius_error_px: float
    intensity_mae: float  # mean |ours - real| over the annotated contact disc, levels 0..255
    real_signal: float  # mean |real - f0| over the same disc: the scale the error compares to


def compare_press(optics: OpticalModel, presses: BallPresses, i: int) -> tuple[PressComparison, np.ndarray]:
    """Render press i at the optics' resolution; compare at that resolution (pixels scaled to 640 wide)."""
    size = (optics.width, optics.height)
    scale = optics.width / FULL_WIDTH
    real = cv2.resize(presses.frames_rgb[i], size, interpolation=cv2.INTER_AREA).astype(np.float32)
    background = cv2.resize(presses.background_rgb, size, interpolation=cv2.INTER_AREA).astype(np.float32)
    change, _ = optics.intensity_change(ball_indentation(optics, presses.centres_px[i], presses.radii_px[i]))
    ours = np.clip(background + change, 0, 255)
    xo, yo, ro = contact_circle(ours, background)
    xr, yr, rr = contact_circle(real, background)
    yy, xx = np.mgrid[0:optics.height, 0:optics.width]
    cx, cy = presses.centres_px[i] * scale
    disc = np.hypot(xx - cx, yy - cy) <= presses.radii_px[i] * scale
    comp = PressComparison(
        centre_error_px=math.hypot(xo - xr, yo - yr) / scale,
        radius_error_px=abs(ro - rr) / scale,
        intensity_mae=float(np.abs(ours - real)[disc].mean()),
        real_signal=float(np.abs(real - background)[disc].mean()),
    )
    return comp, ours.astype(np.uint8)
