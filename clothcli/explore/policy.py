"""The depth network as a grip policy: score every candidate's 11 cm depth patch, grip the best.

The paper's online test lets its depth CNN pick among the candidates the hand-crafted wrinkle detector
proposes; this is that choice as a `GripPolicy`, so the collection procedure runs it unchanged.
"""

from __future__ import annotations

import numpy as np

from clothcli.collect.procedure import PerceptionSettings
from clothcli.learn.infer import LoadedModel, score_patches
from clothcli.perception.candidates import Candidates
from clothcli.perception.patch import crop_patch
from clothcli.perception.world_frame import WorldGrid


class DepthNetPolicy:
    """argmax over P(grip succeeds) of each candidate's patch; `last_score` keeps the chosen one's."""

    name = "depth_net"

    def __init__(self, model: LoadedModel, settings: PerceptionSettings | None = None) -> None:
        self.model = model
        self.settings = settings or PerceptionSettings()
        self.last_score: float | None = None
        self.last_scores: np.ndarray = np.zeros(0, np.float32)

    def patches(self, candidates: Candidates, grid: WorldGrid) -> np.ndarray:
        s = self.settings
        return np.stack([crop_patch(grid, (float(x), float(y)), s.patch_size_m, s.patch_pixels)
                         for x, y in zip(candidates.x_m, candidates.y_m, strict=True)])

    def choose(self, candidates: Candidates, grid: WorldGrid, rng: np.random.Generator) -> int:
        scores = score_patches(self.model, self.patches(candidates, grid))
        best = int(np.argmax(scores))  # ties: the first, so the choice is deterministic given the image
        self.last_scores, self.last_score = scores, float(scores[best])
        return best
