"""Confidence that means something: temperatures fitted on validation, stored in the model, used by infer and
explore; ECE reported by eval; AUROC as the measure of how well confidence ranks good grips above poor ones.

On the landed code the stop rule read the raw softmax of a network that is over-confident on unseen garments.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch
from learn_store import make_learn_store

from clothcli.learn.calibration import (
    auroc,
    calibrate,
    expected_calibration_error,
    fit_temperature,
    scale,
)
from clothcli.learn.checkpoint import load_checkpoint
from clothcli.learn.evaluate import evaluate_model
from clothcli.learn.infer import load_model, predict_iteration
from clothcli.learn.train import TrainConfig, train
from clothcli.schema import load_schema


def _softmax(z: np.ndarray) -> np.ndarray:
    e = np.exp(z - z.max(1, keepdims=True))
    return e / e.sum(1, keepdims=True)


def _overconfident(n: int, seed: int, true_t: float = 2.5):
    """Logits whose labels were drawn from softmax(logits / true_t): the raw softmax is over-confident."""
    rng = np.random.default_rng(seed)
    logits = rng.normal(0.0, 3.0, size=(n, 5))
    labels = np.array([rng.choice(5, p=p) for p in _softmax(logits / true_t)])
    return _softmax(logits), labels


def test_temperature_is_recovered_and_lowers_the_calibration_error_on_held_out_data():
    probs, labels = _overconfident(4000, 0)
    t = fit_temperature(probs, labels)
    assert t == pytest.approx(2.5, rel=0.1)
    held_probs, held_labels = _overconfident(4000, 1)
    before = expected_calibration_error(held_probs, held_labels)
    after = expected_calibration_error(scale(held_probs, t), held_labels)
    assert before > 0.1 and after < 0.03
    assert (scale(held_probs, t).argmax(1) == held_probs.argmax(1)).all()  # accuracy is untouched
    assert fit_temperature(probs[:3], labels[:3]) == 1.0  # too few to fit on
    assert fit_temperature(probs, np.full(len(labels), -1)) == 1.0  # nothing labelled


def test_auroc_is_the_chance_a_good_grip_scores_above_a_poor_one():
    assert auroc(np.array([0.9, 0.8, 0.2, 0.1]), np.array([1, 1, 0, 0])) == 1.0
    assert auroc(np.array([0.9, 0.8, 0.2, 0.1]), np.array([0, 0, 1, 1])) == 0.0
    assert auroc(np.array([0.5, 0.5, 0.5]), np.array([1, 0, 1])) == 0.5
    assert auroc(np.array([0.3, 0.7]), np.array([1, 1])) is None


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = make_learn_store(tmp_path_factory.mktemp("cal"), n_garments=6, iterations=6)
    out = root / "models" / "tactile"
    train(root, out, TrainConfig("tactile", epochs=2, batch=8, workers=0, device="cpu"))
    return root, out


def test_the_model_carries_its_temperatures_and_infer_and_eval_apply_them(trained):
    root, out = trained
    doc = load_checkpoint(out)
    temps = doc["calibration"]["temperatures"]
    assert doc["calibration"]["fitted_on"] == "validation" and set(temps) == set(doc["head_keys"])
    assert all(0.05 <= t <= 20.0 for t in temps.values())
    model = load_model(out)
    assert model.temperatures == temps
    path = next(root.glob("recordings/*/*/*.h5"))
    calibrated = predict_iteration(model, path)
    model.temperatures = {}
    raw = predict_iteration(model, path)
    for c, r in zip(calibrated.properties, raw.properties, strict=True):
        expected = calibrate({c.key: np.array([r.probabilities])}, temps)[c.key][0]
        np.testing.assert_allclose(c.probabilities, expected, atol=1e-5)
    result = evaluate_model(out, root, load_schema())
    assert result.temperatures == temps
    assert set(result.ece) == {"seen", "unseen"}
    assert all(v is None or 0.0 <= v <= 1.0 for v in result.ece["unseen"].values())
    assert torch.is_tensor(doc["model_state"][next(iter(doc["model_state"]))])
