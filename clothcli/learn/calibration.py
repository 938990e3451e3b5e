"""Confidence that means something: temperature scaling per property head, its error, and how well it ranks.

A network trained with cross-entropy is over-confident on garments it has never touched, and the
exploration's stop rule ("washing method's top probability ≥ 0.75") reads that number literally. So after
training each head gets one temperature T, fitted on the validation set (seen garments, iterations not
trained on) by minimising the negative log-likelihood of softmax(logits / T) (Guo et al., 2017): the ranking
of classes, hence every accuracy, is unchanged. The temperatures travel inside the model file
(`calibration`), and `infer`, `eval` and `explore` apply them. Pure numpy on probability arrays:
softmax(log p / T) equals softmax(logits / T).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from clothcli.learn.datasets import MISSING

T_BOUNDS = (0.05, 20.0)
MIN_SAMPLES = 8  # fewer labelled validation samples than this: keep T = 1 (nothing to fit on)
ECE_BINS = 10


def scale(probs: np.ndarray, temperature: float) -> np.ndarray:
    """Probabilities (N, C) as the same logits divided by `temperature` would give."""
    p = np.asarray(probs, np.float64)
    if p.size == 0 or temperature == 1.0:
        return p
    z = np.log(np.clip(p, 1e-12, None)) / float(temperature)
    z -= z.max(axis=-1, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=-1, keepdims=True)


def _nll(probs: np.ndarray, targets: np.ndarray, temperature: float) -> float:
    p = scale(probs, temperature)
    return float(-np.log(np.clip(p[np.arange(len(targets)), targets], 1e-12, None)).mean())


def fit_temperature(probs: np.ndarray, targets: np.ndarray) -> float:
    """The T minimising the NLL of the labelled rows (golden-section search on log T; the NLL is convex in 1/T)."""
    targets = np.asarray(targets)
    mask = targets != MISSING
    if int(mask.sum()) < MIN_SAMPLES:
        return 1.0
    p, t = np.asarray(probs, np.float64)[mask], targets[mask].astype(np.int64)
    lo, hi = math.log(T_BOUNDS[0]), math.log(T_BOUNDS[1])
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    fa, fb = _nll(p, t, math.exp(a)), _nll(p, t, math.exp(b))
    for _ in range(60):
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - ratio * (hi - lo)
            fa = _nll(p, t, math.exp(a))
        else:
            lo, a, fa = a, b, fb
            b = lo + ratio * (hi - lo)
            fb = _nll(p, t, math.exp(b))
    return float(math.exp((lo + hi) / 2.0))


def fit_temperatures(probs: dict[str, np.ndarray], targets: np.ndarray, keys: list[str]) -> dict[str, float]:
    if len(targets) == 0:
        return {k: 1.0 for k in keys}
    return {k: round(fit_temperature(probs[k], targets[:, j]), 5) for j, k in enumerate(keys)}


def calibrate(probs: dict[str, np.ndarray], temperatures: dict[str, float] | None) -> dict[str, np.ndarray]:
    """Every head's probabilities under its temperature (heads without one are left as they are)."""
    temperatures = temperatures or {}
    return {k: scale(v, float(temperatures.get(k, 1.0))) for k, v in probs.items()}


def given_good_grip(probs: dict[str, np.ndarray], quality_key: str) -> dict[str, np.ndarray]:
    """Each property's class probabilities marginalised over whether the touch gave good data.

    With P(good) = q from the grip-quality head, a good touch's answer is the network's, a poor touch's says
    nothing (uniform over the classes): P(class) = q · p(class) + (1 − q) / C. The top probability is then the
    chance that the answer is right, so a confident-looking answer from a poor touch is discounted. Probabilities
    without a quality head are returned as they are.
    """
    if quality_key not in probs:
        return dict(probs)
    q = float(np.asarray(probs[quality_key], np.float64)[-1])
    return {k: discounted(np.asarray(p, np.float64), len(p), q) for k, p in probs.items() if k != quality_key}


def discounted(p, n_classes: int, p_good: float):
    """P(class) over C classes when the touch was good with probability `p_good` (else uniform)."""
    return p_good * p + (1.0 - p_good) / n_classes


def temperatures_of(doc: dict[str, Any]) -> dict[str, float]:
    """The temperatures stored in a model file ({} for a model trained before calibration existed: T = 1)."""
    cal = doc.get("calibration") or {}
    return {str(k): float(v) for k, v in (cal.get("temperatures") or {}).items()}


def expected_calibration_error(probs: np.ndarray, targets: np.ndarray, bins: int = ECE_BINS) -> float | None:
    """Top-label ECE: |accuracy − confidence| averaged over equal-width confidence bins, weighted by count."""
    targets = np.asarray(targets)
    mask = targets != MISSING
    if not mask.any():
        return None
    p, t = np.asarray(probs, np.float64)[mask], targets[mask]
    confidence, predicted = p.max(axis=1), p.argmax(axis=1)
    correct = (predicted == t).astype(np.float64)
    which = np.minimum((confidence * bins).astype(int), bins - 1)
    total = 0.0
    for b in range(bins):
        inside = which == b
        if inside.any():
            total += inside.sum() * abs(correct[inside].mean() - confidence[inside].mean())
    return float(total / len(t))


def auroc(scores: np.ndarray, positive: np.ndarray) -> float | None:
    """Area under the ROC curve: the chance that a positive scores above a negative (ties count half)."""
    scores, positive = np.asarray(scores, np.float64), np.asarray(positive, bool)
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if n_pos == 0 or n_neg == 0:
        return None
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores), np.float64)
    sorted_scores = scores[order]
    i = 0
    while i < len(scores):  # average ranks over ties
        j = i
        while j + 1 < len(scores) and sorted_scores[j + 1] == sorted_scores[i]:
            j += 1
        ranks[order[i:j + 1]] = (i + j) / 2.0 + 1.0
        i = j + 1
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))
