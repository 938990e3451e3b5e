"""Network inputs from stored arrays: pure functions shared by training, evaluation and inference.

Tactile input is the frame MINUS the sensor's own no-contact background, resized to the model's input.
Why: the paper names the five GelSight sensors' different optics as a cause of its unseen-garment gap;
the background carries exactly that per-sensor illumination, and the difference keeps only what the
cloth did to the gel (texture and deformation). It stays 3-channel, so ImageNet's first conv still fits.
Pre-contact frames become ~zero, which is the paper's "blank images" at the start of a thin garment's
sequence.

The printed marker dots are removed from the frame and the background before the difference
(`markers="remove"`, the default of new models; `perception/markers.py` says why); a model stores which
(`"keep"`: the frames as recorded, the paper's input and every model trained before).
"""

from __future__ import annotations

import cv2
import numpy as np

from clothcli.learn.options import LEGACY_MARKERS
from clothcli.perception.markers import remove_markers

TACTILE_SCALE = 64.0  # intensity difference per unit of network input (a firm press is ~40-80 levels)
DEPTH_SCALE_M = 0.02  # heights per unit of network input (wrinkles are a few cm)
INTENSITY_OFFSET_MAX = 12.0 / TACTILE_SCALE  # augmentation: random offset per channel, in input units


def markers_of(doc: dict) -> str:
    """What a model (checkpoint document) did with the markers: models from before the choice kept them."""
    return str(doc.get("markers", LEGACY_MARKERS))


def resize_to(image: np.ndarray, input_hw: tuple[int, int]) -> np.ndarray:
    """INTER_AREA to (h, w); uint8 stays uint8, so a cache of resized frames gives the same inputs."""
    h, w = input_hw
    if image.shape[:2] == (h, w):
        return image
    return cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)


def tactile_frame(image: np.ndarray, input_hw: tuple[int, int], markers: str = LEGACY_MARKERS) -> np.ndarray:
    """A recorded (H, W, 3) uint8 frame or background → uint8 at the input size, its markers removed first
    (at the recorded resolution, where a dot is still a dot) when `markers` is "remove"."""
    image = np.asarray(image)
    return resize_to(remove_markers(image) if markers == "remove" else image, input_hw)


def tactile_difference(frame: np.ndarray, background: np.ndarray) -> np.ndarray:
    """Frame and background at the input size (uint8, from `tactile_frame`) → (3, h, w) float32 input."""
    diff = (np.asarray(frame).astype(np.float32) - np.asarray(background).astype(np.float32)) / TACTILE_SCALE
    return np.ascontiguousarray(diff.transpose(2, 0, 1))


def tactile_input(frame: np.ndarray, background: np.ndarray, input_hw: tuple[int, int],
                  markers: str = LEGACY_MARKERS) -> np.ndarray:
    """(H, W, 3) uint8 recorded frame and background → (3, h, w) float32 difference image."""
    return tactile_difference(tactile_frame(frame, input_hw, markers), tactile_frame(background, input_hw, markers))


def tactile_sequence(frames: np.ndarray, background: np.ndarray, input_hw: tuple[int, int],
                     markers: str = LEGACY_MARKERS) -> np.ndarray:
    """(T, H, W, 3) → (T, 3, h, w)."""
    b = tactile_frame(background, input_hw, markers)
    return np.stack([tactile_difference(tactile_frame(f, input_hw, markers), b) for f in frames])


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
