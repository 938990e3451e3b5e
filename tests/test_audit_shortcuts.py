"""bench/audit_shortcuts.py: logistic regressions on non-touch numbers, on the model's own split."""

from __future__ import annotations

import json

import numpy as np
import pytest
from bench_scripts import load_bench
from learn_store import make_learn_store

from clothcli.learn.checkpoint import save_checkpoint
from clothcli.learn.train import TrainConfig, split_for
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog


@pytest.fixture(scope="module")
def audit():
    return load_bench("audit_shortcuts")


def test_logistic_regression_separates_what_is_separable(audit):
    rng = np.random.default_rng(0)
    x = rng.normal(size=(200, 3))
    y = np.argmax(x @ np.array([[0.0, 2.0, -2.0], [0.0, 3.0, 1.0], [0.0, -1.0, 3.0]]), axis=1)  # linear classes
    pred = audit.fit_predict(x[:150], y[:150], [x[150:]], 3)[0]
    assert (pred == y[150:]).mean() > 0.9


def test_the_audit_runs_on_the_models_split_beside_the_networks(audit, tmp_path, capsys):
    root = make_learn_store(tmp_path / "data", n_garments=6, iterations=5)
    with Catalog.open(root, create=False) as catalog:  # the audit reads only the model's split
        split = split_for(catalog, load_schema(), TrainConfig("tactile"))
    save_checkpoint(root / "models" / "tactile" / "model.pt", {"network": "tactile", "split": split.to_dict()})
    cnn = tmp_path / "t2.json"
    cnn.write_text(json.dumps([{"network": "tactile", "input": "image", "scores": {
        s: [{"key": "thickness", "accuracy": 0.5}] for s in ("seen", "unseen")}}]))
    out = tmp_path / "audit.json"
    assert audit.main([str(root), "--cnn", str(cnn), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "| Thickness |" in text and "LR scalars unseen" in text and "CNN image unseen" in text
    doc = json.loads(out.read_text())
    assert set(doc["accuracy"]) == {"scalars", "image stats", "both"}
    assert sum(doc["counts"].values()) > 0
    assert audit.main([str(tmp_path / "nowhere")]) == 1  # one line, not a traceback
    assert "audit_shortcuts:" in capsys.readouterr().err
