"""What an exploration concludes from its trials: pure functions on class-probability arrays.

A trial is confident when it touched the cloth (contact) and its confidence reaches the threshold (the
paper: 0.75). Two stop rules say what the confidence is:
- WASHING, the paper's: the washing method's top probability (discounted by P(good data) where the network
  has a grip-quality head). The paper reads it as a sign of the data's quality ("if the probability is low,
  it is likely the tactile data is ambiguous");
- GOOD_DATA: P(good data) itself, from the grip judge (or head): the same question asked of the instrument
  that answers it. On the simulated benchmark the washing method's probability does not tell a poor grip from
  a good one (AUROC 0.49) but flags an unfamiliar garment, which another touch does not make familiar
  (README, "Table III").
The paper's robot stops at that trial and keeps its prediction ("last confident"). When no trial gets there
within the trial budget, the most confident trial with contact stands in (a choice the paper does not
describe; marked 'fallback').
`fuse` is beyond the paper: the normalised product of the contact trials' probabilities, i.e. Bayes
with a flat prior over independent touches of the same garment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from clothcli.learn.calibration import given_good_grip
from clothcli.learn.options import GRIP_HEAD

CONFIDENCE_KEY = "washing_method"
WASHING, GOOD_DATA = "washing", "good-data"
STOP_RULES = (GOOD_DATA, WASHING)

Probs = dict[str, np.ndarray]  # property key → class probabilities (sum 1)


@dataclass(frozen=True)
class TrialView:
    """What the decision needs of one trial: contact, and the tactile network's output (None: no frames)."""

    contact: bool
    probs: Probs | None


@dataclass(frozen=True)
class Decision:
    probs: Probs | None  # None: no trial produced a prediction at all
    decided_by: int | None  # index of the trial whose prediction stands (None when fused or nothing)
    method: str  # 'confident', 'fallback', 'fused', 'none'
    confident: bool  # whether the answer reaches the threshold (the fused one judged on its own)


def confidence(probs: Probs | None, rule: str = WASHING) -> float:
    """WASHING: the washing method's top probability, discounted by the grip-quality head where the network has
    one; GOOD_DATA: P(good data) (0 without a grip-quality head: `ExploreSettings.for_model` refuses that)."""
    if probs is None:
        return 0.0
    if rule == GOOD_DATA:
        return float(np.asarray(probs[GRIP_HEAD])[-1]) if GRIP_HEAD in probs else 0.0
    if CONFIDENCE_KEY not in probs:
        return 0.0
    return float(np.max(given_good_grip(probs, GRIP_HEAD)[CONFIDENCE_KEY]))


def is_confident(trial: TrialView, threshold: float, rule: str = WASHING) -> bool:
    """Only a trial with contact can be confident: a miss's blank frames say nothing of the cloth."""
    return bool(trial.contact and trial.probs is not None and confidence(trial.probs, rule) >= threshold)


def last_confident(trials: list[TrialView], threshold: float, rule: str = WASHING) -> Decision:
    confident = [i for i, t in enumerate(trials) if is_confident(t, threshold, rule)]
    if confident:
        i = confident[-1]
        return Decision(trials[i].probs, i, "confident", True)
    with_probs = [i for i, t in enumerate(trials) if t.probs is not None]
    pool = [i for i in with_probs if trials[i].contact] or with_probs
    if not pool:
        return Decision(None, None, "none", False)
    best = max(pool, key=lambda i: (confidence(trials[i].probs, rule), -i))  # ties: the earliest
    return Decision(trials[best].probs, best, "fallback", False)


def normalised_product(stack: list[np.ndarray]) -> np.ndarray:
    """Elementwise product of probability vectors, renormalised (in log space: many small numbers)."""
    log = np.log(np.clip(np.asarray(stack, np.float64), 1e-12, None)).sum(0)
    e = np.exp(log - log.max())
    return e / e.sum()


def fuse(trials: list[TrialView], threshold: float, rule: str = WASHING) -> Decision:
    """Normalised product over the trials with contact (over all with a prediction if none had contact).
    Confident: WASHING, the fused answer judged on its own; GOOD_DATA, when a confident trial is among them."""
    with_probs = [t for t in trials if t.probs is not None]
    used = [t for t in with_probs if t.contact] or with_probs
    if not used:
        return Decision(None, None, "none", False)
    each = [given_good_grip(t.probs, GRIP_HEAD) for t in used]  # a poor touch's vote counts for less
    probs = {k: normalised_product([p[k] for p in each]) for k in each[0]}
    sure = (any(is_confident(t, threshold, rule) for t in used) if rule == GOOD_DATA
            else confidence(probs, rule) >= threshold)
    return Decision(probs, None, "fused", sure)


def first_trial(trials: list[TrialView], threshold: float, rule: str = WASHING) -> Decision:
    """'Without re-trial': the first trial's prediction, whatever its quality."""
    if not trials or trials[0].probs is None:
        return Decision(None, None, "none", False)
    return Decision(trials[0].probs, 0, "first", is_confident(trials[0], threshold, rule))
