"""The paper's Table III for this data: closed-loop exploration of unseen garments, several times each.

Each exploration's trials give three answers at once, so the columns are paired (same trials, same
garments, same seeds): 'without re-trial' is the first trial's prediction whatever its quality, 'with
re-trial' the last confident trial's (the paper's robot), 'fused' the normalised product of the contact
trials' probabilities (beyond the paper). A garment is 'easy' when its explorations took fewer than two
trials on average, as the paper defines it. Ground truth: the catalog's current labels (sim_truth on
the simulated rig, a person's labels where given).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clothcli.collect.session import StopRequest
from clothcli.errors import ClothError, DeviceError, ModelError
from clothcli.explore.compare import Comparison, paired_grips
from clothcli.explore.decision import GOOD_DATA, WASHING, Decision
from clothcli.explore.loop import ExploreModels, ExploreSettings, explore_garment
from clothcli.learn.calibration import auroc
from clothcli.learn.checkpoint import load_checkpoint, model_split
from clothcli.learn.splits import Split, garment_list, split_conflicts
from clothcli.schema import Schema
from clothcli.store.catalog import Catalog

STOP_RULE_WORDS = {GOOD_DATA: "(P(good data))", WASHING: "(washing method's top probability)"}
COLUMNS = ("first", "retrial", "fused")  # without re-trial, with re-trial (last confident), fused
EXPLORATION_STREAM = 0xE7_9105
BASELINE_POLICY = "random"


class EvaluationInterrupted(ClothError):
    exit_code = 130


def exploration_seed(seed: int, garment_id: int, repeat: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(garment_id), int(repeat), EXPLORATION_STREAM])
               .generate_state(1)[0] >> 1)


def resolve_garments(catalog: Catalog, spec: str, tactile_model_path: str, schema: Schema) -> list[int]:
    """'test': the unseen garments of the tactile model's split; 'all'; or a comma list of ids. Each must
    have labels (the ground truth)."""
    spec = spec.strip()
    if spec == "test":
        split = Split.from_dict(load_checkpoint(tactile_model_path)["split"])
        ids = sorted(split.test_garments)
        if not ids:
            raise ClothError(f"{tactile_model_path}: its split has no unseen (test) garments")
    elif spec == "all":
        ids = sorted(int(g["garment_id"]) for g in catalog.garments())
    else:
        try:
            ids = sorted({int(part) for part in spec.split(",") if part.strip()})
        except ValueError:
            raise ClothError(f"--garments {spec!r}: give 'test', 'all' or ids like 3,7,12") from None
    if not ids:
        raise ClothError(f"--garments {spec!r}: no garments")
    for gid in ids:
        if catalog.garment(gid) is None:
            raise ClothError(f"garment {gid} is not in the catalog at {catalog.root}")
        if not catalog.labels(gid, schema):
            raise ClothError(f"garment {gid} has no labels under this schema: no ground truth to score against")
    return ids


@dataclass
class ExplorationOutcome:
    garment_id: int
    repeat: int
    session_id: str
    seed: int
    trials: int
    contacts: list[bool]
    confident: bool  # the re-trial answer reached the threshold
    correct: dict[str, dict[str, bool]]  # column → property key → whether the answer matched the label
    # per trial with contact: (its confidence under the stop rule, the washing method's discounted top probability,
    # the simulator's grip quality) — for the bad-grip AUROC
    contact_trials: list[tuple[float, float, str]] = field(default_factory=list)


def score(decision: Decision, truth: dict[str, int]) -> dict[str, bool]:
    """Per labelled property: right or wrong (no prediction at all counts as wrong)."""
    probs = decision.probs
    return {key: bool(probs is not None and key in probs and int(np.argmax(probs[key])) == int(label))
            for key, label in truth.items()}


@dataclass
class TableThree:
    garments: list[int]
    repeats: int
    seed: int
    settings: ExploreSettings
    names: dict[str, str]
    chance: dict[str, float]
    outcomes: list[ExplorationOutcome] = field(default_factory=list)
    comparison: Comparison | None = None

    def trials_by_garment(self) -> dict[int, float]:
        out: dict[int, list[int]] = {}
        for o in self.outcomes:
            out.setdefault(o.garment_id, []).append(o.trials)
        return {g: float(np.mean(v)) for g, v in out.items()}

    @property
    def easy_garments(self) -> list[int]:
        return sorted(g for g, mean in self.trials_by_garment().items() if mean < 2.0)

    @property
    def easy_share(self) -> float:
        by = self.trials_by_garment()
        return len(self.easy_garments) / len(by) if by else 0.0

    @property
    def mean_trials(self) -> float:
        return float(np.mean([o.trials for o in self.outcomes])) if self.outcomes else 0.0

    @property
    def confident_share(self) -> float:
        return float(np.mean([o.confident for o in self.outcomes])) if self.outcomes else 0.0

    def accuracy(self, column: str, key: str, garments: list[int] | None = None) -> float | None:
        keep = None if garments is None else set(garments)
        hits = [o.correct[column][key] for o in self.outcomes
                if key in o.correct[column] and (keep is None or o.garment_id in keep)]
        return float(np.mean(hits)) if hits else None

    def mean_accuracy(self, column: str, garments: list[int] | None = None) -> float | None:
        values = [a for a in (self.accuracy(column, k, garments) for k in self.names) if a is not None]
        return float(np.mean(values)) if values else None

    def graded_trials(self) -> list[tuple[float, float, bool]]:
        """(confidence, washing probability, good grip) of every contact trial whose grip the simulator graded."""
        return [(c, w, q == "good") for o in self.outcomes for c, w, q in o.contact_trials if q]

    @property
    def bad_grip_share(self) -> float | None:
        graded = self.graded_trials()
        return float(np.mean([not good for *_, good in graded])) if graded else None

    def _graded_auroc(self, column: int) -> float | None:
        graded = self.graded_trials()
        return auroc(np.array([g[column] for g in graded]), np.array([g[-1] for g in graded])) if graded else None

    @property
    def bad_grip_auroc(self) -> float | None:
        """How well the stop rule's confidence ranks good grips above poor ones (the simulator's ground truth;
        0.5: not at all, 1: perfectly); None without graded grips of both kinds (a real rig grades none)."""
        return self._graded_auroc(0)

    @property
    def washing_auroc(self) -> float | None:
        """The same for the washing method's (discounted) top probability, the paper's confidence."""
        return self._graded_auroc(1)

    def summary_line(self) -> str:
        line = (f"{len(self.outcomes)} explorations ({len(self.garments)} garments × {self.repeats}); "
                f"mean trials {self.mean_trials:.2f}; easy garments (< 2 trials on average) "
                f"{self.easy_share:.0%}; confident {self.confident_share:.0%}; stop rule {self.settings.rule} "
                f"{STOP_RULE_WORDS[self.settings.rule]} ≥ {self.settings.threshold:.2f}, at most "
                f"{self.settings.max_trials} trials")
        area = self.bad_grip_auroc
        if area is not None:
            line += (f"; poor grips among contact trials {self.bad_grip_share:.0%}, the confidence separates good "
                     f"from poor grips with AUROC {area:.2f}")
            if self.settings.rule != WASHING:
                line += f" (the washing method's probability: {self.washing_auroc:.2f})"
        return line


Event = Callable[[str, dict[str, Any]], None]


def check_model_splits(models: ExploreModels) -> None:
    """A depth model trained on the tactile model's unseen garments would have seen the evaluation's cloth."""
    tactile, depth = model_split(models.tactile.path), model_split(models.depth.path)
    if tactile is None or depth is None or tactile.test_hash == depth.test_hash:
        return
    leaked = split_conflicts(depth, tactile)
    if leaked:
        raise ModelError(f"--depth-model {models.depth.path}: it trained on garments {garment_list(leaked)}, "
                         f"which the tactile model holds out as unseen (test set {tactile.test_hash}); train "
                         "the depth model on the tactile model's split: --split-file with its split.json")


def run_evaluation(catalog: Catalog, models: ExploreModels, garments: list[int], repeats: int, seed: int,
                   settings: ExploreSettings, schema: Schema, compare: bool = False, stop: StopRequest | None = None,
                   on_event: Event | None = None) -> TableThree:
    """`repeats` explorations of each garment (seeded by (seed, garment, repeat)); with `compare`, each is
    followed by the same number of random-choice grips on the same seed (same cloth, same sensor)."""
    from clothcli.collect.policies import policy_by_name

    check_model_splits(models)
    settings = settings.for_model(models.tactile)
    stop = stop or StopRequest()
    emit = on_event or (lambda kind, payload: None)
    result = TableThree(list(garments), repeats, seed, settings, {p.key: p.name for p in schema.properties},
                        {p.key: p.chance for p in schema.properties},
                        comparison=Comparison("depth_net", BASELINE_POLICY) if compare else None)
    total = len(garments) * repeats
    for gid in garments:
        truth = catalog.labels(gid, schema)
        for repeat in range(repeats):
            ex = explore_garment(catalog, gid, models, settings, exploration_seed(seed, gid, repeat), stop, emit,
                                 extra={"purpose": "table_iii", "evaluation_seed": seed, "repeat": repeat})
            _check_status(ex.status, ex.message, len(result.outcomes), total, ex.session_id)
            outcome = ExplorationOutcome(
                gid, repeat, ex.session_id, ex.seed, len(ex.trials), ex.contacts, ex.retrial.confident,
                {"first": score(ex.first, truth), "retrial": score(ex.retrial, truth),
                 "fused": score(ex.fused, truth)},
                [(float(t.confidence), float(t.washing_probability), t.grip_quality)
                 for t in ex.trials if t.contact and t.confidence is not None])
            if result.comparison is not None and ex.trials:
                baseline, status, session_id = paired_grips(catalog, ex, policy_by_name(BASELINE_POLICY), stop)
                _check_status(status, "", len(result.outcomes), total, session_id)
                result.comparison.add([(t.contact, t.outcome) for t in ex.trials], baseline)
            result.outcomes.append(outcome)
            emit("exploration", {"exploration": ex, "outcome": outcome})
    return result


def _check_status(status: str, message: str, done: int, total: int, session_id: str) -> None:
    if status == "interrupted":
        raise EvaluationInterrupted(f"evaluation interrupted after {done} of {total} explorations; every finished "
                                    f"trial is stored (last session {session_id})")
    if status == "aborted":
        raise DeviceError(f"evaluation stopped: session {session_id} aborted: {message}")
