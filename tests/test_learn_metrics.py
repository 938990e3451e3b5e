"""The numbers behind Table II, against values computed by hand: masked multi-head loss and accuracy,
per-head accuracy, majority baseline, confusion, NLL, the mean over properties, and the grip score of
the depth network (accuracy, random choice, network choice, top quarter)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from clothcli.learn.datasets import MISSING
from clothcli.learn.evaluate import grip_score
from clothcli.learn.metrics import masked_loss, mean_accuracy, score_all, score_head


def test_masked_loss_sums_the_heads_mean_cross_entropy_over_labelled_samples_only():
    # head a: logits [0, ln 3] give softmax [1/4, 3/4]; head b: [ln 2, 0] give [2/3, 1/3]
    a = torch.tensor([[0.0, math.log(3)], [0.0, math.log(3)], [0.0, math.log(3)]], requires_grad=True)
    b = torch.tensor([[math.log(2), 0.0]] * 3, requires_grad=True)
    c = torch.zeros(3, 4, requires_grad=True)  # head c: nothing labelled in this batch
    targets = torch.tensor([[1, 0, MISSING], [0, MISSING, MISSING], [MISSING, 1, MISSING]])
    loss, correct, counted = masked_loss({"a": a, "b": b, "c": c}, targets, ["a", "b", "c"])
    loss_a = (-math.log(3 / 4) - math.log(1 / 4)) / 2  # samples 0 and 1
    loss_b = (-math.log(2 / 3) - math.log(1 / 3)) / 2  # samples 0 and 2
    assert loss.item() == pytest.approx(loss_a + loss_b, rel=1e-6)
    assert correct.tolist() == [1, 1, 0]  # a: argmax 1 right for sample 0 only; b: argmax 0 right for sample 0
    assert counted.tolist() == [2, 2, 0]
    loss.backward()
    assert c.grad is not None and torch.count_nonzero(c.grad) == 0  # in the graph (DDP), at weight 0
    assert torch.count_nonzero(a.grad[2]) == 0 and torch.count_nonzero(b.grad[1]) == 0  # masked samples


def test_score_head_accuracy_majority_confusion_and_nll():
    probs = np.array([[0.7, 0.2, 0.1], [0.1, 0.6, 0.3], [0.5, 0.4, 0.1], [0.2, 0.2, 0.6], [0.3, 0.3, 0.4]])
    targets = np.array([0, 1, 1, MISSING, 1])
    s = score_head("p", probs, targets, 3)
    assert s.n == 4
    assert s.accuracy == pytest.approx(2 / 4)  # predicted 0, 1, 0, 2 against 0, 1, 1, 1 (row 3 unlabelled)
    assert s.majority == pytest.approx(3 / 4)  # always answering class 1
    assert s.confusion == [[1, 0, 0], [1, 1, 1], [0, 0, 0]]
    assert s.loss == pytest.approx(-(math.log(0.7) + math.log(0.6) + math.log(0.4) + math.log(0.3)) / 4)


def test_score_head_with_nothing_labelled():
    s = score_head("p", np.full((2, 2), 0.5), np.array([MISSING, MISSING]), 2)
    assert (s.n, s.accuracy, s.majority, s.loss) == (0, None, None, None)
    assert s.confusion == [[0, 0], [0, 0]]


def test_score_all_and_the_mean_over_properties_skip_unmeasured_heads():
    probs = {"x": np.array([[0.9, 0.1], [0.2, 0.8]]), "y": np.array([[0.5, 0.5], [0.5, 0.5]])}
    targets = np.array([[0, MISSING], [0, MISSING]])
    scores = score_all(probs, targets, ["x", "y"], [2, 2])
    assert [s.accuracy for s in scores] == [0.5, None]
    assert mean_accuracy(scores) == pytest.approx(0.5)  # y is not counted as 0
    assert mean_accuracy([]) is None
    assert [s.n for s in score_all(probs, np.zeros((0, 2), np.int64), ["x", "y"], [2, 2])] == [0, 0]


def test_grip_score_by_hand():
    # P(success) per grip and whether it succeeded
    p = np.array([0.9, 0.2, 0.6, 0.4, 0.8, 0.1, 0.7, 0.3])
    success = np.array([1, 0, 0, 1, 1, 0, 1, 0])
    g = grip_score(np.stack([1 - p, p], 1), success)
    assert g.n == 8 and g.chance == 0.5
    # chosen (p >= 0.5): grips 0, 2, 4, 6; right where chosen == success: 0, 1, 4, 5, 6, 7
    assert g.accuracy == pytest.approx(6 / 8)
    assert g.random_choice == pytest.approx(4 / 8)  # the base rate
    assert g.network_choice == pytest.approx(3 / 4)  # grips 0, 4, 6 of the chosen 0, 2, 4, 6 succeed
    assert g.top_quarter == pytest.approx(1.0)  # the two highest scores (0.9, 0.8) both succeed


def test_grip_score_when_the_network_chooses_nothing():
    g = grip_score(np.array([[0.9, 0.1], [0.8, 0.2]]), np.array([1, 0]))
    assert g.network_choice is None and g.accuracy == pytest.approx(0.5) and g.top_quarter == 0.0
    empty = grip_score(np.zeros((0, 2)), np.zeros(0))
    assert (empty.n, empty.accuracy, empty.random_choice) == (0, None, None)
