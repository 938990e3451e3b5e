"""The gel check: a deposit on the gel (dust, skin oil) shows in the no-contact background, before any touch.

Why: the network reads the frame minus the background, and a deposit sits in both, so its dark spot cancels
out; what is left of it (a dull, smooth patch in the imprint) is hard to tell from a soft fabric. A person
reviewing the raw frames sees the spot at once. So the grip judge also compares the iteration's background
with the same gel's usual one, the per-pixel median of the backgrounds of its training iterations (one
reference per sensor id, stored in the model): the share of the image darker than usual by DARKER_LEVELS.

It assumes a gel's background is stable between iterations (it is, on the simulated rig; on a real sensor
LED warm-up and wear drift it slowly, which a threshold of 10 levels over a patch tolerates). For a gel
the model has no reference for, the check says nothing (None), and the judge reads it as average.

Pure functions on arrays; nothing here reads files.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterable

import numpy as np

from clothcli.learn.preprocess import resize_to

DARKER_LEVELS = 10.0  # a pixel this much darker than usual (mean over R, G, B) is under a deposit: 5 × the noise
MIN_BACKGROUNDS = 5  # a reference needs this many backgrounds of the gel (its median ignores the odd smudged one)


def reference_backgrounds(backgrounds: Iterable[tuple[str, np.ndarray]], input_hw: tuple[int, int]
                          ) -> dict[str, np.ndarray]:
    """(sensor id, background (H, W, 3) uint8) pairs → each sensor's median background at `input_hw`, uint8;
    only sensors with at least MIN_BACKGROUNDS backgrounds."""
    by_sensor: dict[str, list[np.ndarray]] = defaultdict(list)
    for sensor_id, background in backgrounds:
        by_sensor[str(sensor_id)].append(resize_to(np.asarray(background), input_hw))
    return {sensor: np.median(np.stack(images), axis=0).round().astype(np.uint8)
            for sensor, images in sorted(by_sensor.items()) if len(images) >= MIN_BACKGROUNDS}


def deposit_share(background: np.ndarray, reference: np.ndarray | None) -> float | None:
    """The share of the image where `background` is darker than the gel's `reference` by DARKER_LEVELS; the
    background is resized to the reference's size. None without a reference."""
    if reference is None:
        return None
    ref = np.asarray(reference, np.float32)
    seen = resize_to(np.asarray(background), ref.shape[:2]).astype(np.float32)
    return float(((ref - seen).mean(axis=2) > DARKER_LEVELS).mean())
