"""Which wrinkle candidate to grip: a pluggable policy.

The paper's data collection picks a candidate at random; its closed-loop exploration lets a depth CNN
score each candidate's 11 cm patch and grips the best. Both are a `GripPolicy`; the procedure only
calls `choose` and records the policy's `name` in each iteration file.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from clothcli.errors import ClothError
from clothcli.perception.candidates import Candidates
from clothcli.perception.world_frame import WorldGrid


@runtime_checkable
class GripPolicy(Protocol):
    name: str

    def choose(self, candidates: Candidates, grid: WorldGrid, rng: np.random.Generator) -> int:
        """Index into `candidates` (never empty) of the point to grip; `rng` is the iteration's own stream."""
        ...


class RandomPolicy:
    """Uniform over the candidates: the paper's autonomous data collection."""

    name = "random"

    def choose(self, candidates: Candidates, grid: WorldGrid, rng: np.random.Generator) -> int:
        return int(rng.integers(len(candidates)))


class StrongestPolicy:
    """The candidate with the strongest ridge (a deterministic baseline for comparisons)."""

    name = "strongest"

    def choose(self, candidates: Candidates, grid: WorldGrid, rng: np.random.Generator) -> int:
        return int(np.argmax(candidates.strength_m))


POLICIES: dict[str, type] = {"random": RandomPolicy, "strongest": StrongestPolicy}


def policy_by_name(name: str) -> GripPolicy:
    try:
        return POLICIES[name]()
    except KeyError:
        raise ClothError(f"unknown grip policy {name!r}; known: {', '.join(sorted(POLICIES))}") from None
