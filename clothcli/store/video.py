"""Decoding GelSight video and image files (mp4/avi/png) to RGB arrays, torch-free.

Shared by `infer` on a video and the ICRA18 importer, so both read files the same way.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from clothcli.errors import RecordingError


def decode_video_rgb(path: str | Path) -> tuple[np.ndarray, int]:
    """Every decodable frame as RGB uint8 (T, H, W, 3), and the frame count the container declares (0 if none).

    Raises RecordingError when the file does not open or yields no frame; a caller that must refuse a
    truncated file compares the two counts.
    """
    cap = cv2.VideoCapture(str(path))
    frames: list[np.ndarray] = []
    try:
        if not cap.isOpened():
            raise RecordingError(f"{Path(path).name} cannot be opened: not a readable video (corrupt?)")
        declared = max(int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0)
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            frames.append(cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB))
    finally:
        cap.release()
    if not frames:
        raise RecordingError(f"{Path(path).name}: not a readable video (no decodable frame; corrupt?)")
    return np.stack(frames), declared


def read_image_rgb(path: str | Path) -> np.ndarray:
    """An image file as RGB uint8 (H, W, 3)."""
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise RecordingError(f"{Path(path).name} is not a readable image")
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
