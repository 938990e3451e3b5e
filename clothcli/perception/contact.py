"""Contact on GelSight frames, judged against the sensor's own no-contact background frame.

Pure functions. The measure divides the difference by the locally blurred background, so a sensor whose
LEDs are brighter or dimmer (the paper used five elastomers with different optics) gives the same
measure for the same press; a median filter removes single-pixel sensor noise before thresholding.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

# Which verdict a recording's stored per-frame measure came from: bump it when the measure or the verdict
# changes, and recordings judged by an older one are re-judged (once, into the training cache).
VERDICT_VERSION = 1
DEFAULT_DOWNSCALE = 4
DEFAULT_PIXEL_THRESHOLD = 0.10  # relative intensity change counted as "touched"
DEFAULT_AREA_THRESHOLD = 0.015  # touched share of the sensor that makes a frame a contact frame


@dataclass(frozen=True)
class ContactVerdict:
    contact: bool
    score: float  # the largest touched share over the frames (0..1)
    max_contact_index: int  # frame with the largest touched share; -1 for an empty video
    frame_scores: np.ndarray  # touched share per frame


def _prepare(image: np.ndarray, downscale: int) -> np.ndarray:
    img = np.asarray(image)
    if downscale > 1:
        h, w = img.shape[:2]
        img = cv2.resize(img, (max(w // downscale, 1), max(h // downscale, 1)), interpolation=cv2.INTER_AREA)
    return img.astype(np.float32)


def contact_map(frame: np.ndarray, background: np.ndarray, downscale: int = DEFAULT_DOWNSCALE) -> np.ndarray:
    """Relative change of each (downscaled) pixel against the background, max over colour channels."""
    f = _prepare(frame, downscale)
    b = _prepare(background, downscale)
    b_smooth = cv2.GaussianBlur(b, (0, 0), 3.0)
    rel = np.abs(f - b) / (b_smooth + 8.0)
    rel = rel.max(axis=2) if rel.ndim == 3 else rel
    return cv2.medianBlur(rel.astype(np.float32), 5)


def frame_contact_score(frame: np.ndarray, background: np.ndarray, downscale: int = DEFAULT_DOWNSCALE,
                        pixel_threshold: float = DEFAULT_PIXEL_THRESHOLD) -> float:
    """The share of the sensor area whose intensity changed by more than `pixel_threshold`."""
    return float((contact_map(frame, background, downscale) > pixel_threshold).mean())


def judge_contact(frames: np.ndarray, background: np.ndarray, downscale: int = DEFAULT_DOWNSCALE,
                  pixel_threshold: float = DEFAULT_PIXEL_THRESHOLD,
                  area_threshold: float = DEFAULT_AREA_THRESHOLD) -> ContactVerdict:
    """The automatic verdict of an iteration: did any frame touch a large enough area?"""
    if len(frames) == 0:
        return ContactVerdict(False, 0.0, -1, np.zeros(0, np.float32))
    scores = np.array([frame_contact_score(f, background, downscale, pixel_threshold) for f in frames],
                      dtype=np.float32)
    best = float(scores.max())
    # latest frame among the (near-)maximal ones: the force keeps rising until the gripper stops
    index = int(np.flatnonzero(scores >= best - 1e-6)[-1])
    return ContactVerdict(best >= area_threshold, best, index, scores)


def stored_verdict(verdict: ContactVerdict | None) -> dict:
    """The per-frame measure a recording stores (IterationRecord fields), so training never re-scans it."""
    if verdict is None:
        return {}
    return {"frame_scores": np.asarray(verdict.frame_scores, np.float32), "verdict_version": VERDICT_VERSION,
            "max_contact_index": int(verdict.max_contact_index)}
