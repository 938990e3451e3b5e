"""The one renderer of an iteration's pixels: frames, the change against the background, closure strips.

Every view draws from here (the contact sheet of `show` and `review --export`, the terminal review's
preview, the web grid's thumbnails, the rerun recording), so a frame, its change map and the frames
picked from a closure look the same everywhere. Pure numpy/OpenCV: the thumbnail workers of
`review --web` draw without matplotlib's figure machinery.

The change map is `perception.contact.contact_map` (the measure behind the automatic verdict) in percent,
coloured with magma on a 0..`change_scale_pct` scale.
"""

from __future__ import annotations

import cv2
import numpy as np

from clothcli.perception.contact import contact_map

CHANGE_MIN_SCALE_PCT = 30.0  # the change map's colour scale reaches at least this (so noise stays dark)
MAX_CONTACT_RGB = (214, 39, 40)  # the red that marks the max-contact frame in every view (#d62728)
_MAGMA_RGB = cv2.applyColorMap(np.arange(256, dtype=np.uint8).reshape(-1, 1), cv2.COLORMAP_MAGMA)[:, 0, ::-1]


def magma_lut_rgb() -> np.ndarray:
    """The change map's colours, (256, 3) uint8 RGB: also the sheet's colour bar."""
    return _MAGMA_RGB.copy()


def sample_frame_indices(n_frames: int, count: int, must_include: int = -1) -> list[int]:
    """`count` frame indices spread evenly over the video, always holding `must_include` (if >= 0)."""
    if n_frames <= 0:
        return []
    count = max(1, min(count, n_frames))
    picked = {int(round(x)) for x in np.linspace(0, n_frames - 1, count)}
    if 0 <= must_include < n_frames and must_include not in picked:
        nearest = min(picked, key=lambda i: (abs(i - must_include), i))
        picked.discard(nearest)
        picked.add(must_include)
    return sorted(picked)


def fit_width(image: np.ndarray, max_width_px: int) -> np.ndarray:
    """Shrink (area average) to at most `max_width_px` wide: a cell shows no more, and draws faster."""
    h, w = image.shape[:2]
    if w <= max_width_px:
        return image
    return cv2.resize(image, (max_width_px, max(1, round(h * max_width_px / w))), interpolation=cv2.INTER_AREA)


def fit_box(image: np.ndarray, width_px: int, height_px: int) -> np.ndarray:
    """Resize to exactly (width_px, height_px): area average when shrinking, linear when growing."""
    h, w = image.shape[:2]
    shrink = width_px < w or height_px < h
    return cv2.resize(image, (width_px, height_px), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def change_percent(frame: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Relative change against the background (%), the contact measure's map (downscaled like it)."""
    return 100.0 * contact_map(frame, background)


def change_scale_pct(change_pct: np.ndarray) -> float:
    """The top of the colour scale: the 99th percentile, at least CHANGE_MIN_SCALE_PCT."""
    top = float(np.percentile(change_pct, 99)) if change_pct.size else 0.0
    return max(CHANGE_MIN_SCALE_PCT, top)


def change_rgb(change_pct: np.ndarray, scale_pct: float | None = None) -> np.ndarray:
    """The change map coloured (magma, 0 % black .. scale purple-yellow), uint8 RGB."""
    top = change_scale_pct(change_pct) if scale_pct is None else float(scale_pct)
    levels = np.clip(np.asarray(change_pct, np.float32) * (255.0 / max(top, 1e-6)), 0, 255).astype(np.uint8)
    return _MAGMA_RGB[levels]


def outline(image: np.ndarray, rgb: tuple[int, int, int], thickness_px: int) -> np.ndarray:
    """A copy with a coloured frame drawn inside its border."""
    out = image.copy()
    t = max(1, thickness_px)
    out[:t], out[-t:], out[:, :t], out[:, -t:] = rgb, rgb, rgb, rgb
    return out


THUMB_WIDTH_PX = 384  # two 192 px panels over a strip of STRIP_FRAMES frames
STRIP_FRAMES = 6


def thumbnail_rgb(frames_rgb: np.ndarray, background_rgb: np.ndarray, max_contact_index: int,
                  width_px: int = THUMB_WIDTH_PX, strip_frames: int = STRIP_FRAMES) -> np.ndarray:
    """The grid's picture of one iteration, uint8 RGB.

    Top: the max-contact frame and its change against the background (what the contact verdict saw).
    Bottom: a strip of the closure's frames in time order, the max-contact one outlined red.
    """
    half = width_px // 2
    h, w = background_rgb.shape[:2] if background_rgb.ndim == 3 else (3, 4)
    top_h = max(1, round(half * h / max(w, 1)))
    cell_w = width_px // strip_frames
    cell_h = max(1, round(cell_w * h / max(w, 1)))
    canvas = np.full((top_h + 2 + cell_h, width_px, 3), 24, np.uint8)
    n = int(frames_rgb.shape[0])
    if n == 0 or max_contact_index < 0:
        canvas[:top_h, :half] = fit_box(background_rgb, half, top_h) if background_rgb.ndim == 3 else 24
        return canvas
    best = frames_rgb[max_contact_index]
    canvas[:top_h, :half] = fit_box(best, half, top_h)
    canvas[:top_h, half:2 * half] = fit_box(change_rgb(change_percent(best, background_rgb)), half, top_h)
    for slot, i in enumerate(sample_frame_indices(n, strip_frames, max_contact_index)):
        cell = fit_box(frames_rgb[i], cell_w, cell_h)
        if i == max_contact_index:
            cell = outline(cell, MAX_CONTACT_RGB, 2)
        canvas[top_h + 2:, slot * cell_w:(slot + 1) * cell_w] = cell
    return canvas


def encode_jpeg(image_rgb: np.ndarray, quality: int = 88) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(image_rgb[..., ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()
