"""Losses and accuracies of multi-head predictions where some targets are missing (masked out)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F

from clothcli.learn.datasets import MISSING


def masked_loss(logits: dict[str, torch.Tensor], targets: torch.Tensor, keys: list[str]
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Sum over heads of the mean cross-entropy over the labelled samples; (loss, correct, counted) per head.

    A head without a label in the batch still joins the graph at weight 0, so DDP sees every
    parameter take part in every step.
    """
    loss = torch.zeros((), device=targets.device)
    correct = torch.zeros(len(keys))
    counted = torch.zeros(len(keys))
    for j, key in enumerate(keys):
        out, t = logits[key], targets[:, j]
        mask = t != MISSING
        loss = loss + 0.0 * out.sum()
        if mask.any():
            loss = loss + F.cross_entropy(out[mask], t[mask])
            correct[j] = (out[mask].argmax(1) == t[mask]).sum().item()
            counted[j] = mask.sum().item()
    return loss, correct, counted


@torch.no_grad()
def predict(model: torch.nn.Module, loader, device: torch.device, keys: list[str]
            ) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Softmax probabilities per head (N, C) and the targets (N, heads) over a whole loader."""
    model.eval()
    probs: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    targets: list[np.ndarray] = []
    for x, t in loader:
        out = model(x.to(device))
        for k in keys:
            probs[k].append(torch.softmax(out[k].float(), 1).cpu().numpy())
        targets.append(t.numpy())
    if not targets:
        return {k: np.zeros((0, 0), np.float32) for k in keys}, np.zeros((0, len(keys)), np.int64)
    return {k: np.concatenate(v) for k, v in probs.items()}, np.concatenate(targets)


@dataclass(frozen=True)
class HeadScore:
    key: str
    n: int  # labelled samples
    accuracy: float | None  # None when nothing was labelled
    majority: float | None  # accuracy of always answering this set's most common class
    confusion: list[list[int]]  # [true class][predicted class]
    loss: float | None


def score_head(key: str, probs: np.ndarray, targets: np.ndarray, n_classes: int) -> HeadScore:
    mask = targets != MISSING
    conf = np.zeros((n_classes, n_classes), np.int64)
    if not mask.any():
        return HeadScore(key, 0, None, None, conf.tolist(), None)
    t, p = targets[mask], probs[mask]
    pred = p.argmax(1)
    np.add.at(conf, (t, pred), 1)
    nll = float(-np.log(np.clip(p[np.arange(len(t)), t], 1e-12, None)).mean())
    majority = float(np.bincount(t, minlength=n_classes).max() / len(t))
    return HeadScore(key, int(mask.sum()), float((pred == t).mean()), majority, conf.tolist(), nll)


def score_all(probs: dict[str, np.ndarray], targets: np.ndarray, keys: list[str], sizes: list[int]
              ) -> list[HeadScore]:
    return [score_head(k, probs[k], targets[:, j] if len(targets) else targets.reshape(0), n)
            for j, (k, n) in enumerate(zip(keys, sizes, strict=True))]


def mean_accuracy(scores: list[HeadScore]) -> float | None:
    values = [s.accuracy for s in scores if s.accuracy is not None]
    return float(np.mean(values)) if values else None
