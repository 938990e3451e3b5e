"""One closed-loop exploration of a garment: an 'explore' session whose trials are gripping iterations.

The collection procedure runs unchanged (`collect.session.collect`) with the depth network as its grip
policy; after each iteration the tactile network predicts from the record, the verdict is written into
the iteration file (attrs `x_explore_*`) and the session ends at the first confident trial or after
`max_trials`. Every trial is stored exactly as a collected iteration is (atomic file + catalog row), so
an interrupted exploration keeps every finished trial and `clothcli data check` finds it clean.
"""

from __future__ import annotations

import dataclasses
import math
import secrets
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clothcli.collect.session import SessionPlan, StopRequest, collect
from clothcli.errors import ClothError, ModelError
from clothcli.explore.decision import (
    GOOD_DATA,
    STOP_RULES,
    WASHING,
    Decision,
    TrialView,
    confidence,
    first_trial,
    fuse,
    is_confident,
    last_confident,
)
from clothcli.explore.policy import DepthNetPolicy
from clothcli.learn.infer import CONFIDENCE_THRESHOLD, LoadedModel, Prediction, load_model, predict_record
from clothcli.learn.options import GRIP_HEAD
from clothcli.rig.config import DEFAULT_RIG_PATH
from clothcli.schema import Schema, load_schema
from clothcli.store.catalog import Catalog, make_session_id
from clothcli.store.recording import IterationRecord

EXPLORE_KIND = "explore"
DEFAULT_MAX_TRIALS = 5

Event = Callable[[str, dict[str, Any]], None]


@dataclass(frozen=True)
class ExploreSettings:
    threshold: float = CONFIDENCE_THRESHOLD  # the confidence (of `stop_on`) that ends the exploration
    max_trials: int = DEFAULT_MAX_TRIALS
    fuse: bool = False  # final answer: normalised product of the contact trials instead of the last confident
    rig_path: str | None = None  # None: the default simulated rig
    stop_on: str | None = None  # decision.STOP_RULES; None: GOOD_DATA where the tactile model has a grip judge

    def check(self) -> None:
        if not 0.0 < self.threshold <= 1.0:
            raise ClothError(f"--threshold must lie in (0, 1], got {self.threshold}")
        if self.max_trials < 1:
            raise ClothError(f"--max-trials must be at least 1, got {self.max_trials}")
        if self.stop_on is not None and self.stop_on not in STOP_RULES:
            raise ClothError(f"--stop-on {self.stop_on!r}: give one of {', '.join(STOP_RULES)}")

    def for_model(self, tactile: LoadedModel) -> ExploreSettings:
        """These settings with the stop rule resolved for `tactile`. The default is GOOD_DATA where the model has a
        grip judge (it saw reviewed poor grips), else the paper's rule: a head trained without poor grips says
        "good" everywhere. An explicit GOOD_DATA needs a grip-quality head at least."""
        self.check()
        if self.stop_on == GOOD_DATA and GRIP_HEAD not in tactile.keys:
            raise ModelError(f"--stop-on {GOOD_DATA}: {tactile.path} has no grip-quality head (trained with "
                             f"--no-grip-head); give --stop-on {WASHING}")
        default = GOOD_DATA if tactile.grip_judge is not None and GRIP_HEAD in tactile.keys else WASHING
        return dataclasses.replace(self, stop_on=self.stop_on or default)

    @property
    def rule(self) -> str:
        return self.stop_on or WASHING

    @property
    def resolved_rig(self) -> str:
        return str(Path(self.rig_path).resolve()) if self.rig_path else str(DEFAULT_RIG_PATH)


@dataclass
class ExploreModels:
    tactile: LoadedModel
    depth: LoadedModel


def load_models(tactile_path: str | Path, depth_path: str | Path, schema: Schema | None = None) -> ExploreModels:
    """Both networks, each checked to be the kind its option names (a swapped pair is one clear line)."""
    schema = schema or load_schema()
    tactile = load_model(tactile_path, schema)
    if tactile.network == "depth":
        raise ModelError(f"--tactile-model {tactile_path}: this is a depth (grip-success) model; give a tactile "
                         "or video model")
    depth = load_model(depth_path, schema)
    if depth.network != "depth":
        raise ModelError(f"--depth-model {depth_path}: this is a {depth.network} model; give a depth "
                         "(grip-success) model (`clothcli train depth`)")
    return ExploreModels(tactile, depth)


@dataclass
class Trial:
    index: int  # the iteration index in the exploration session (0 = first trial)
    outcome: str  # contact / slipped / no_contact / fault
    contact: bool
    depth_score: float | None  # the depth network's P(grip succeeds) for the chosen point
    prediction: Prediction | None  # the tactile network's, None when the trial recorded no frames
    confident: bool
    fault_reason: str = ""
    grip_quality: str = ""  # the simulator's ground truth ('good', or the causes of a poor grip); '' on a real rig
    rule: str = WASHING  # the stop rule its confidence is read under (decision.STOP_RULES)

    def view(self) -> TrialView:
        return TrialView(self.contact, None if self.prediction is None else self.prediction.probabilities())

    @property
    def confidence(self) -> float | None:
        """The confidence the stop rule reads, None without a prediction."""
        return None if self.prediction is None else confidence(self.view().probs, self.rule)

    @property
    def washing_probability(self) -> float | None:
        """The washing method's top probability, discounted by P(good data) (the paper's confidence)."""
        return None if self.prediction is None else confidence(self.view().probs, WASHING)

    def attrs(self, threshold: float) -> dict[str, Any]:
        """Stored in the iteration file, so a trial's verdict can be read back without re-running the models."""
        def number(value: float | None) -> float:
            return math.nan if value is None else float(value)

        return {"explore_depth_score": number(self.depth_score), "explore_confidence": number(self.confidence),
                "explore_washing_probability": number(self.washing_probability), "explore_stop_rule": self.rule,
                "explore_confident": bool(self.confident), "explore_threshold": float(threshold)}


def judge_trial(rec: IterationRecord, tactile: LoadedModel, depth_score: float | None, threshold: float,
                rule: str = WASHING) -> Trial:
    prediction = None
    if rec.n_frames > 0:
        prediction = predict_record(tactile, rec, f"trial {rec.iteration_index + 1}")
    trial = Trial(rec.iteration_index, rec.outcome, bool(rec.contact), depth_score, prediction, False,
                  rec.fault_reason, str(rec.attrs.get("sim_grip_quality", "") or ""), rule)
    trial.confident = is_confident(trial.view(), threshold, rule)
    return trial


@dataclass
class Exploration:
    garment_id: int
    session_id: str
    seed: int
    status: str  # finished / interrupted / aborted
    settings: ExploreSettings
    trials: list[Trial] = field(default_factory=list)
    sensor_id: str = ""
    message: str = ""

    def views(self) -> list[TrialView]:
        return [t.view() for t in self.trials]

    @property
    def first(self) -> Decision:
        return first_trial(self.views(), self.settings.threshold, self.settings.rule)

    @property
    def retrial(self) -> Decision:
        return last_confident(self.views(), self.settings.threshold, self.settings.rule)

    @property
    def fused(self) -> Decision:
        return fuse(self.views(), self.settings.threshold, self.settings.rule)

    @property
    def final(self) -> Decision:
        return self.fused if self.settings.fuse else self.retrial

    @property
    def contacts(self) -> list[bool]:
        return [t.contact for t in self.trials]


def named(probs: dict[str, np.ndarray] | None, schema: Schema) -> list[dict[str, Any]]:
    """Per property: key, name, predicted class (key and name) and its probability."""
    if probs is None:
        return []
    out = []
    for prop in schema.properties:
        if prop.key not in probs:
            continue
        p = np.asarray(probs[prop.key])
        best = int(np.argmax(p))
        out.append({"key": prop.key, "name": prop.name, "class_index": best, "class_key": prop.classes[best].key,
                    "class_name": prop.classes[best].name, "probability": float(p[best])})
    return out


def exploration_dict(ex: Exploration, schema: Schema) -> dict[str, Any]:
    final = ex.final
    return {
        "garment_id": ex.garment_id, "session_id": ex.session_id, "seed": ex.seed, "status": ex.status,
        "threshold": ex.settings.threshold, "stop_on": ex.settings.rule, "max_trials": ex.settings.max_trials,
        "fuse": ex.settings.fuse,
        "trials": len(ex.trials), "method": final.method, "confident": final.confident,
        "decided_by_trial": None if final.decided_by is None else final.decided_by + 1,
        "prediction": named(final.probs, schema),
        "trial_log": [{"trial": t.index + 1, "outcome": t.outcome, "contact": t.contact,
                       "depth_score": t.depth_score, "confident": t.confident, "confidence": t.confidence,
                       "p_good_data": None if t.prediction is None else t.prediction.grip_quality,
                       "gel_deposit": None if t.prediction is None else t.prediction.gel_deposit,
                       "washing_method_probability": t.washing_probability, "fault_reason": t.fault_reason,
                       "sim_grip_quality": t.grip_quality}
                      for t in ex.trials],
    }


def sensor_overrides(catalog: Catalog, garment_id: int, rig_path: str) -> dict[str, dict[str, Any]]:
    """The device overrides of the garment's newest collect session on the same rig (e.g. a benchmark
    dataset's lower GelSight resolution), so the robot explores with the sensor its data came from."""
    for row in reversed(catalog.sessions(garment_id)):
        config = row["config"]
        if row["kind"] == "collect" and config.get("rig_path") == rig_path:
            return dict(config.get("device_overrides") or {})
    return {}


def explore_garment(catalog: Catalog, garment_id: int, models: ExploreModels, settings: ExploreSettings,
                    seed: int | None = None, stop: StopRequest | None = None, on_event: Event | None = None,
                    extra: dict[str, Any] | None = None) -> Exploration:
    """Trials until one is confident or `max_trials` are done; every trial is stored."""
    settings = settings.for_model(models.tactile)
    rig_path = settings.resolved_rig
    seed = int(seed) if seed is not None else secrets.randbelow(2**31)
    plan = SessionPlan(
        garment_id=int(garment_id), session_id=make_session_id(garment_id, EXPLORE_KIND), seed=seed,
        planned_iterations=settings.max_trials, rig_path=rig_path, policy=DepthNetPolicy.name,
        device_overrides=sensor_overrides(catalog, garment_id, rig_path),
        extra={"tactile_model": models.tactile.path, "depth_model": models.depth.path,
               "threshold": settings.threshold, "stop_on": settings.rule, "fuse": settings.fuse, **(extra or {})},
    )
    policy = DepthNetPolicy(models.depth)
    trials: list[Trial] = []
    emit = on_event or (lambda kind, payload: None)

    def events(kind: str, payload: dict[str, Any]) -> None:
        if kind == "iteration_start":
            policy.last_score = None  # a trial that faults before perception has no score
        emit(kind, payload)

    def on_record(rec: IterationRecord) -> bool:
        trial = judge_trial(rec, models.tactile, policy.last_score, settings.threshold, settings.rule)
        rec.attrs.update(trial.attrs(settings.threshold))
        trials.append(trial)
        emit("trial", {"trial": trial, "plan": plan})
        return trial.confident

    result = collect(catalog, plan, stop=stop, on_event=events, kind=EXPLORE_KIND, policy=policy,
                     on_record=on_record)
    stored = {r.iteration_index for r in catalog.iterations(session_id=plan.session_id)}
    kept = [t for t in trials if t.index in stored]  # a trial abandoned by a second Ctrl-C has no file
    return Exploration(plan.garment_id, plan.session_id, seed, result.status, settings, kept, result.sensor_id,
                       result.message)
