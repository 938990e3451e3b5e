"""Grip choice by the depth network against a baseline policy, paired trial by trial.

For each exploration, the baseline grips the garment as many times with the same session seed: on the
simulated rig the cloth settles the same way at iteration k of either session and the same sensor is
mounted, so the two policies choose among the same candidates of the same depth image and only the
choice differs. The discordant pairs (one policy touched the cloth, the other did not) give an exact
two-sided sign test.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from clothcli.collect.policies import GripPolicy
from clothcli.collect.session import SessionPlan, StopRequest, collect
from clothcli.explore.loop import EXPLORE_KIND, Exploration, sensor_overrides
from clothcli.store.catalog import Catalog, make_session_id


def sign_test_p(wins: int, losses: int) -> float:
    """Two-sided exact binomial test of wins vs losses under p = 0.5 (ties left out)."""
    n = wins + losses
    if n == 0:
        return 1.0
    k = min(wins, losses)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


HELD = "contact"  # the outcome of a fold held to the force threshold (a slipped fold also has contact)


@dataclass
class Comparison:
    """Paired grips of two policies; outcomes as the procedure records them (contact / slipped / ...)."""

    policy: str
    baseline: str
    grips: int = 0
    contacts: dict[str, int] = field(default_factory=lambda: {"policy": 0, "baseline": 0})
    held: dict[str, int] = field(default_factory=lambda: {"policy": 0, "baseline": 0})
    pairs: dict[str, int] = field(default_factory=lambda: {"both": 0, "policy_only": 0, "baseline_only": 0,
                                                             "neither": 0})

    def add(self, policy_outcomes: list[tuple[bool, str]], baseline_outcomes: list[tuple[bool, str]]) -> None:
        """(contact, outcome) of each trial, paired by iteration index."""
        for (a, out_a), (b, out_b) in zip(policy_outcomes, baseline_outcomes, strict=False):
            self.grips += 1
            self.contacts["policy"] += int(a)
            self.contacts["baseline"] += int(b)
            self.held["policy"] += int(out_a == HELD)
            self.held["baseline"] += int(out_b == HELD)
            key = "both" if a and b else "policy_only" if a else "baseline_only" if b else "neither"
            self.pairs[key] += 1

    def rate(self, which: str, held: bool = False) -> float | None:
        hits = (self.held if held else self.contacts)[which]
        return hits / self.grips if self.grips else None

    @property
    def p_value(self) -> float:
        return sign_test_p(self.pairs["policy_only"], self.pairs["baseline_only"])

    def summary_line(self) -> str:
        a, b = self.rate("policy"), self.rate("baseline")
        if a is None or b is None:
            return "no paired grips"
        return (f"{self.grips} paired grips: {self.policy} {a:.1%} vs {self.baseline} {b:.1%} contact "
                f"({(a - b) * 100:+.1f} points); discordant pairs {self.pairs['policy_only']} vs "
                f"{self.pairs['baseline_only']}, sign test p = {self.p_value:.3f}; held to the force threshold "
                f"{self.rate('policy', True):.1%} vs {self.rate('baseline', True):.1%}")


def paired_grips(catalog: Catalog, ex: Exploration, policy: GripPolicy, stop: StopRequest | None = None
                 ) -> tuple[list[tuple[bool, str]], str, str]:
    """The baseline's grips on the exploration's seed, as many as it had trials: ((contact, outcome) per
    grip, status, session)."""
    rig_path = ex.settings.resolved_rig
    plan = SessionPlan(
        garment_id=ex.garment_id, session_id=make_session_id(ex.garment_id, EXPLORE_KIND), seed=ex.seed,
        planned_iterations=len(ex.trials), rig_path=rig_path, policy=policy.name,
        device_overrides=sensor_overrides(catalog, ex.garment_id, rig_path),
        extra={"purpose": "policy_comparison", "paired_with": ex.session_id},
    )
    result = collect(catalog, plan, stop=stop, kind=EXPLORE_KIND, policy=policy)
    rows = sorted(catalog.iterations(session_id=plan.session_id), key=lambda r: r.iteration_index)
    return [(bool(r.contact), r.outcome) for r in rows], result.status, plan.session_id
