"""Removing a GelSight's printed marker dots from a frame, so the tactile networks read the cloth, not the dots.

Why: the markers ride on the gel, so in a frame minus its background each one that moved leaves a dark and
a bright spot. At the networks' input size those spots are as fine as a weave and much stronger: the
pathway audit (`bench/pathway_audit.py`) measured the markers holding most of the fine detail of the change
image, the weave's relief adding 8-15 % to it with the markers and 66 % without. Removing them from the
frame and from the background before the difference keeps the imprint's shading and texture. What is lost
is the markers' own motion (the gel's shear), which `--markers keep` leaves to the network.

How: which pixels are dots, then what lies under them. A grey-level closing (dilate, then erode) along a
line fills every dark spot narrower than the line. A dot is narrow in every direction; a weave's dark valley
is long along itself, so the closing along it does not fill it. The minimum of the closings along four
lines (0, 45, 90, 135 degrees), each a little longer than a dot is wide, therefore fills the dots and leaves
lines, valleys and edges: a pixel is a dot's where that minimum is brighter than the frame by more than
`MARKER_DARKNESS` of its level (the mean of its colours; its neighbours too: the dot's soft rim). Those
pixels take the value of the closing with a disc of the same diameter, which fills a dot from all around it
(on real frames it leaves a third of the error the line closings leave; on a valley it fills the dot to the
level beside the valley).
A frame without markers (taxim's real packs) is left as it is: no shading there is dark enough. Below
`MIN_DISC_PX` (frames under ~115 px wide, where a dot is under 2 px) nothing is removed: a dot is no longer
told from the cloth there. Pure function of the image; the lines and the disc scale with the image's width.
"""

from __future__ import annotations

import cv2
import numpy as np

MARKER_DISC_PX_AT_640 = 14  # the closings' lines and disc at 640 px width: wider than a dot (the sim's 6.4-10 px)
MARKER_DARKNESS = 0.18  # a dot darkens the gel by 40-60 % (the sim's sensors); shading of a press much less
MIN_DISC_PX = 3
REMOVAL_VERSION = 1  # part of the decoded cache's key: a change to what is removed rebuilds the frames


def marker_disc_px(width_px: int) -> int:
    """Odd length of the closings' lines and disc for an image this wide (below MIN_DISC_PX: dots are not
    resolved)."""
    return int(round(MARKER_DISC_PX_AT_640 * width_px / 640)) | 1


def marker_mask(image_rgb: np.ndarray) -> np.ndarray:
    """(H, W) bool: the pixels of the printed dots (their rims included)."""
    image_rgb = np.asarray(image_rgb)
    disc = marker_disc_px(image_rgb.shape[1])
    if disc < MIN_DISC_PX:
        return np.zeros(image_rgb.shape[:2], bool)
    level = image_rgb.mean(axis=2, dtype=np.float32)
    filled = dot_fill(level, disc)
    dark = (filled - level) > MARKER_DARKNESS * np.maximum(filled, 1.0)
    return cv2.dilate(dark.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0


def remove_markers(image_rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 frame → the same frame with its marker dots filled from their surroundings."""
    image_rgb = np.asarray(image_rgb)
    disc = marker_disc_px(image_rgb.shape[1])
    if disc < MIN_DISC_PX:
        return image_rgb
    mask = marker_mask(image_rgb)
    closed = cv2.morphologyEx(image_rgb, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (disc, disc)))
    out = image_rgb.copy()
    out[mask] = closed[mask]
    return out


def dot_fill(level: np.ndarray, length_px: int) -> np.ndarray:
    """The minimum of a grey image's closings along four lines of `length_px`: dots filled, long shapes kept."""
    lines = (np.ones((1, length_px), np.uint8), np.ones((length_px, 1), np.uint8),
             np.eye(length_px, dtype=np.uint8), np.fliplr(np.eye(length_px, dtype=np.uint8)).copy())
    out = None
    for line in lines:
        closed = cv2.morphologyEx(level, cv2.MORPH_CLOSE, line)
        out = closed if out is None else np.minimum(out, closed)
    return out
