"""The simulated reviewer: the person of the paper who marked poor-contact iterations invalid.

The paper (Sec. IV-C) counts two kinds of failed exploration: no contact, found automatically from the
GelSight frames, and "the contact is not good, that collected GelSight images is not clear", marked BY A
PERSON. Tactile networks train on the successful iterations only; the depth network learns the poor ones as
failures. The simulated benchmark has no person, so this module stands in for one. It judges only what a
person looking at the frames would see: each poor-grip cause of the simulator is drawn into the frames by
construction (`sim/press.py`: a bare part of the pad, a seam's ridge, a faint imprint, a smeared relief, a
blob), and the simulator's record of that cause (`x_sim_grip_quality`) stands for what the person saw. Like a
person it errs: it passes `MISS_RATE` of the poor grips as valid and marks `FALSE_ALARM_RATE` of the good
ones invalid, each a seeded draw per recording (keyed on what was recorded, so the same commands give the
same review in any store).

Its verdicts are recorded with source `sim` and author `sim-reviewer`, never as a person's; a person's
review (or any earlier one) is never overridden, and a person's later review wins as always. Nothing that
learns reads the ground truth: training sees only which iterations are valid, as it would after a
person's review.
"""

from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from clothcli.errors import ClothError
from clothcli.store.catalog import Catalog, IterationRow
from clothcli.store.recording import attr_text, open_iteration

SOURCE_SIM = "sim"  # review source of the simulated reviewer (a person's is 'person', accept-auto's 'auto')
AUTHOR = "sim-reviewer"
# A person reviewing frames errs both ways. Assumed, not measured and not tuned to a figure: a person passes
# one poor grip in ten (a corner of bare gel or a slight smear is easy to overlook) and flags one good grip
# in twenty-five as poor (a fold's own shading read as a smudge).
MISS_RATE = 0.10
FALSE_ALARM_RATE = 0.04
STREAM = 0x5EE  # separates the reviewer's draws from every other seeded stream


@dataclass
class ReviewTally:
    """What the simulated reviewer did; `poor_*` and `good_*` use the simulator's truth (reports only)."""

    verdicts: dict[int, str] = field(default_factory=dict)  # iteration id → verdict
    expected: dict[int, int | None] = field(default_factory=dict)  # iteration id → its latest review id when planned
    notes: dict[int, str] = field(default_factory=dict)
    counts: Counter = field(default_factory=Counter)


def _draw(seed: int, recording: str) -> float:
    """A uniform number fixed by (reviewer seed, what was recorded)."""
    digest = hashlib.sha256(f"{seed}:{STREAM}:{recording}".encode()).digest()
    return float(np.random.default_rng(int.from_bytes(digest[:8], "little")).random())


def recording_key(row: IterationRow, session_seed: int | None) -> str:
    """What was recorded: the garment, the simulator's session seed and the iteration. Not the path, whose
    session folder names the time it was collected: keyed on the path, the same `sim dataset` command gave
    another store's reviewer other errors, so no one could rebuild the README's benchmark. A session without
    a seed falls back to its id (unique, but then only that store reviews alike)."""
    session = row.session_id if session_seed is None else f"seed {int(session_seed)}"
    return f"g{row.garment_id}:{session}:i{row.iteration_index}"


def grip_quality(path: Path) -> str | None:
    """The simulator's record of the grip ('good' or its poor causes, '' for a miss); None: not simulated."""
    with open_iteration(path) as h5:
        value = h5.attrs.get("x_sim_grip_quality")
    return None if value is None else attr_text(value)


def judge(contact: bool, quality: str | None, u: float, miss_rate: float = MISS_RATE,
          false_alarm_rate: float = FALSE_ALARM_RATE) -> tuple[str, str]:
    """(verdict, note) of one iteration as the reviewer sees it; `u` is its uniform draw."""
    if not contact:
        return "invalid", "no contact (the automatic verdict)"
    if quality is None:
        raise ClothError("no simulator record of the grip: the simulated reviewer reviews simulated recordings only")
    if quality in ("", "good"):
        if u < false_alarm_rate:
            return "invalid", "looked poor to the reviewer (a false alarm)"
        return "valid", "good contact"
    if u < miss_rate:
        return "valid", "good contact (a poor grip the reviewer missed)"
    return "invalid", f"poor contact: {quality.replace('+', ', ')}"


def plan_reviews(catalog: Catalog, rows: list[IterationRow], seed: int = 0, miss_rate: float = MISS_RATE,
                 false_alarm_rate: float = FALSE_ALARM_RATE) -> ReviewTally:
    """The verdict of every still unreviewed row (reviewed ones are left to whoever reviewed them)."""
    for name, rate in (("miss rate", miss_rate), ("false-alarm rate", false_alarm_rate)):
        if not 0.0 <= rate <= 1.0:
            raise ClothError(f"{name} must be between 0 and 1, got {rate}")
    tally = ReviewTally()
    session_seeds: dict[str, int | None] = {}
    for row in rows:
        if row.review_verdict is not None:
            tally.counts["already reviewed"] += 1
            continue
        history = catalog.review_history(row.id)
        if history and history[-1]["verdict"] != "withdrawn":  # reviewed since `rows` were read
            tally.counts["reviewed meanwhile (kept)"] += 1
            continue
        tally.expected[row.id] = int(history[-1]["id"]) if history else None
        quality = grip_quality(catalog.iteration_path(row)) if row.contact else ""
        if row.contact and quality is None:
            raise ClothError(f"{row.path}: no simulator record of the grip (x_sim_grip_quality); the simulated "
                             "reviewer reviews simulated recordings only")
        if row.session_id not in session_seeds:
            session_seeds[row.session_id] = (catalog.session(row.session_id) or {}).get("seed")
        u = _draw(seed, recording_key(row, session_seeds[row.session_id]))
        verdict, note = judge(row.contact, quality, u, miss_rate, false_alarm_rate)
        tally.verdicts[row.id], tally.notes[row.id] = verdict, note
        truth = "no contact" if not row.contact else ("good" if quality in ("", "good") else "poor")
        tally.counts[f"{truth} → {verdict}"] += 1
    return tally


def review_store(catalog: Catalog, rows: list[IterationRow], seed: int = 0, miss_rate: float = MISS_RATE,
                 false_alarm_rate: float = FALSE_ALARM_RATE) -> ReviewTally:
    """Plan and record the verdicts in one transaction (all or none)."""
    tally = plan_reviews(catalog, rows, seed, miss_rate, false_alarm_rate)
    # each verdict only where the iteration's review history is still what was planned on: a person who
    # reviews one meanwhile (another process) keeps their verdict
    ids = catalog.add_reviews([(iid, verdict, SOURCE_SIM, AUTHOR, tally.notes[iid])
                               for iid, verdict in tally.verdicts.items()], expect_latest=tally.expected)
    for iid, new_id in zip(list(tally.verdicts), ids, strict=True):
        if new_id is None:
            del tally.verdicts[iid]
            tally.counts["reviewed meanwhile (kept)"] += 1
    return tally
