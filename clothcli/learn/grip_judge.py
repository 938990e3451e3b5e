"""The grip judge: P(the touch gave good data) from a few global statistics of the imprint, learnt from the reviews.

Why beside the network's grip-quality head: on the simulated benchmark the head, sharing the trunk with the
eleven property heads, learns cues of the garments it trained on and told poor grips from good ones on unseen
garments with an AUROC of 0.59, while a logistic regression on thirteen numbers of the same image (the
network's own input) reached 0.72: poor data shows in how the imprint looks as a whole (a faint or smeared
relief is weak in contrast for its sharpness, a bare part of the pad shortens the imprint, a seam's ridge moves
its centre), which a linear model on global statistics reads the same way on any garment. Three more numbers
come from the contact verdict's touched share per frame (how much of the pad the cloth finally covers, when
the press peaked in the closure, and whether it was still spreading there): a partial or light grip covers
less of the pad, and a creeping fold is still spreading when the gripper stops. One more comes from the gel
check (`gel_check.py`): how much of the no-contact background is darker than the same gel's usual one, which is
where a deposit on the gel shows (the network's input cancels it). The statistics are of the frame as recorded,
its printed markers kept (`JUDGE_MARKERS`), even for a network that reads them removed: the markers ride on the
gel, and their drag is how a GelSight shows a fold creeping or sliding. README, "Grip judge", gives what each adds
on unseen garments. It is fitted when the tactile network is trained with its
grip-quality head (good: valid iterations; poor: contact, yet the review said invalid), stored in the model
file, and read by `infer` and `explore` in place of the head.

Pure functions on arrays; nothing here reads files.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

from clothcli.learn.gel_check import deposit_share
from clothcli.learn.options import LEGACY_MARKERS
from clothcli.learn.preprocess import TACTILE_SCALE

STATS = ("mean_r", "mean_g", "mean_b", "std_r", "std_g", "std_b", "abs_mean", "area_30", "area_60",
         "centroid_row", "extent_rows", "extent_cols", "gradient")
L2 = 1.0  # ridge penalty on the standardised coefficients (a prior, not fitted to a figure)
DYNAMICS = ("contact_peak", "peak_time", "contact_rise")
CHECKS = ("gel_deposit",)
FEATURES = STATS + DYNAMICS + CHECKS  # the order of `judge_features`; a judge stores the names it was fitted on
RISE_FRAMES = 3  # "still spreading": the touched share gained over this many frames up to the peak
MIN_PER_CLASS = 5  # fewer poor (or good) reviewed grips than this: no judge, the head stands
_NEWTON_STEPS = 50
JUDGE_MARKERS = LEGACY_MARKERS  # the judge reads the frames with their markers kept (stored with it as "markers")


def judge_markers(judge: dict[str, Any], model_markers: str) -> str:
    """What the judge's statistics are of: a judge fitted before it said so read the network's own input."""
    return str(judge.get("markers", model_markers))


def grip_stats(x: np.ndarray) -> np.ndarray:
    """The network's tactile input (C, h, w): (frame − background) / TACTILE_SCALE, global view in channels 0-2
    → the thirteen statistics of STATS (change in intensity levels; areas and extents as shares of the image)."""
    diff = np.asarray(x, np.float32)[:3].transpose(1, 2, 0) * np.float32(TACTILE_SCALE)
    return np.array(change_stats(diff, diff.mean(axis=2)), np.float64)


def change_stats(diff: np.ndarray, grey: np.ndarray) -> list[float]:
    """STATS of a change image (H, W, 3) in intensity levels, the gradient taken on `grey` (the change's mean over
    the channels, at whatever resolution the caller reads texture). Shared with bench/audit_shortcuts.py."""
    change = np.abs(diff).sum(axis=2)
    h, w = change.shape
    strong = change > 60.0
    rows = np.flatnonzero(strong.any(axis=1))
    cols = np.flatnonzero(strong.any(axis=0))
    grey = np.asarray(grey, np.float32)
    gradient = float(np.hypot(cv2.Sobel(grey, cv2.CV_32F, 1, 0), cv2.Sobel(grey, cv2.CV_32F, 0, 1)).mean())
    return [*diff.mean(axis=(0, 1)).tolist(), *diff.std(axis=(0, 1)).tolist(), float(np.abs(diff).mean()),
            float((change > 30.0).mean()), float(strong.mean()),
            float(np.nonzero(strong)[0].mean() / h) if strong.any() else 0.0,
            float((rows[-1] - rows[0] + 1) / h) if rows.size else 0.0,
            float((cols[-1] - cols[0] + 1) / w) if cols.size else 0.0, gradient]


def contact_dynamics(frame_scores: np.ndarray, index: int) -> list[float]:
    """DYNAMICS of the contact verdict's touched share per frame (`judge_contact`), `index` the max-contact frame:
    the share there, the frame's place in the closure (0 first, 1 last) and the share gained over RISE_FRAMES."""
    scores = np.asarray(frame_scores, np.float64)
    if scores.size == 0:
        return [0.0, 0.0, 0.0]
    index = int(np.clip(index, 0, scores.size - 1))
    return [float(scores[index]), index / max(scores.size - 1, 1),
            float(scores[index] - scores[max(index - RISE_FRAMES, 0)])]


def judge_features(x: np.ndarray, frame_scores: np.ndarray, index: int, deposit: float | None = None) -> np.ndarray:
    """FEATURES of one touch: `grip_stats` of the network's input at the max-contact frame, its dynamics, and
    the gel check's `deposit` share (None: unknown, NaN here, read as the training average)."""
    check = np.nan if deposit is None else float(deposit)
    return np.array([*grip_stats(x), *contact_dynamics(frame_scores, index), check], np.float64)


def gel_deposit(judge: dict[str, Any] | None, background: np.ndarray, sensor_id: str | None) -> float | None:
    """The gel check of one background against the reference the judge holds for that sensor (None: no
    reference, e.g. a gel the model never saw, or a judge fitted before the check)."""
    references = (judge or {}).get("gel_references") or {}
    reference = references.get(str(sensor_id)) if sensor_id is not None else None
    return deposit_share(background, None if reference is None else np.asarray(reference))


def fit_judge(features: np.ndarray, good: np.ndarray, names: tuple[str, ...] = FEATURES) -> dict[str, Any] | None:
    """Ridge logistic regression (Newton's method) of `good` on standardised `features` (columns `names`); None
    when either class has fewer than MIN_PER_CLASS examples. Returned as plain lists, for the model file."""
    x, y = np.asarray(features, np.float64), np.asarray(good, np.float64)
    if x.ndim != 2 or x.shape[1] != len(names):
        raise ValueError(f"features have {x.shape[-1] if x.ndim else 0} columns, names {len(names)}")
    if len(x) == 0 or min(int(y.sum()), int(len(y) - y.sum())) < MIN_PER_CLASS:
        return None
    unknown = np.isnan(x)  # a check that could not be made reads as the column's average (no evidence)
    if unknown.any():
        known_mean = np.where(unknown, 0.0, x).sum(axis=0) / np.maximum((~unknown).sum(axis=0), 1)
        x = np.where(unknown, known_mean, x)
    mean, std = x.mean(axis=0), x.std(axis=0) + 1e-9
    z = np.hstack([(x - mean) / std, np.ones((len(x), 1))])
    coef = np.zeros(z.shape[1])
    penalty = np.diag([L2] * (z.shape[1] - 1) + [0.0])  # the intercept is not shrunk
    for _ in range(_NEWTON_STEPS):
        p = 1.0 / (1.0 + np.exp(-z @ coef))
        gradient = z.T @ (p - y) + penalty @ coef
        hessian = (z * (p * (1.0 - p))[:, None]).T @ z + penalty
        step = np.linalg.solve(hessian, gradient)
        coef -= step
        if np.abs(step).max() < 1e-8:
            break
    return {"stats": list(names), "mean": mean.tolist(), "std": std.tolist(), "coef": coef[:-1].tolist(),
            "bias": float(coef[-1]), "n_good": int(y.sum()), "n_poor": int(len(y) - y.sum())}


def p_good(judge: dict[str, Any], features: np.ndarray) -> np.ndarray:
    """P(good data) for each row of `features` (FEATURES columns; or one row). A judge reads the columns it was
    fitted on, so one fitted before DYNAMICS existed (its "stats" are STATS) reads the image statistics only."""
    columns = [FEATURES.index(name) for name in judge["stats"]]
    chosen = np.asarray(features, np.float64)[..., columns]
    z = np.nan_to_num((chosen - np.asarray(judge["mean"])) / np.asarray(judge["std"]), nan=0.0)  # unknown: average
    return 1.0 / (1.0 + np.exp(-(z @ np.asarray(judge["coef"]) + float(judge["bias"]))))
