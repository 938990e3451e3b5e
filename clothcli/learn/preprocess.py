"""Network inputs from stored arrays: pure functions shared by training, evaluation and inference.

Tactile input is the frame MINUS the sensor's own no-contact background, resized to the model's input.
Why: the paper names the five GelSight sensors' different optics as a cause of its unseen-garment gap;
the background carries exactly that per-sensor illumination, and the difference keeps only what the
cloth did to the gel (texture and deformation). It stays 3-channel, so ImageNet's first conv still fits.
Pre-contact frames become ~zero, which is the paper's "blank images" at the start of a thin garment's
sequence.
"""

from __future__ import annotations

import cv2
import numpy as np

TACTILE_SCALE = 64.0  # intensity difference per unit of network input (a firm press is ~40-80 levels)
DEPTH_SCALE_M = 0.02  # heights per unit of network input (wrinkles are a few cm)
INTENSITY_OFFSET_MAX = 12.0 / TACTILE_SCALE  # augmentation: random offset per channel, in input units


def resize_to(image: np.ndarray, input_hw: tuple[int, int]) -> np.ndarray:
    """INTER_AREA to (h, w); uint8 stays uint8, so a cache of resized frames gives the same inputs."""
    h, w = input_hw
    if image.shape[:2] == (h, w):
        return image
    return cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)


def tactile_input(frame: np.ndarray, background: np.ndarray, input_hw: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) uint8 frame and background → (3, h, w) float32 difference image."""
    f = resize_to(np.asarray(frame), input_hw).astype(np.float32)
    b = resize_to(np.asarray(background), input_hw).astype(np.float32)
    return np.ascontiguousarray(((f - b) / TACTILE_SCALE).transpose(2, 0, 1))


def tactile_sequence(frames: np.ndarray, background: np.ndarray, input_hw: tuple[int, int]) -> np.ndarray:
    """(T, H, W, 3) → (T, 3, h, w)."""
    b = resize_to(np.asarray(background), input_hw)
    return np.stack([tactile_input(f, b, input_hw) for f in frames])


def add_intensity_offset(x: np.ndarray, rng: np.random.Generator,
                         max_offset: float = INTENSITY_OFFSET_MAX) -> np.ndarray:
    """The paper's augmentation: a random value added to the image intensity (one per colour channel,
    the same for every frame of a sequence, as a sensor's brightness drift would be)."""
    offset = rng.uniform(-max_offset, max_offset, size=3).astype(np.float32)
    shape = (3, 1, 1) if x.ndim == 3 else (1, 3, 1, 1)
    return x + offset.reshape(shape)


def depth_input(patch_m: np.ndarray, side_px: int) -> np.ndarray:
    """(P, P) heights with NaN → (1, side, side) float32 relative to the patch's median height.

    The grip depends on the shape of the wrinkle, not on how high the table is; unknown pixels are set
    to the median (flat), so they neither look like a ridge nor like a hole.
    """
    patch = np.asarray(patch_m, np.float32)
    known = np.isfinite(patch)
    if not known.any():
        return np.zeros((1, side_px, side_px), np.float32)
    median = float(np.median(patch[known]))
    rel = np.where(known, patch - median, 0.0).astype(np.float32) / DEPTH_SCALE_M
    return resize_to(rel, (side_px, side_px))[None].astype(np.float32)
