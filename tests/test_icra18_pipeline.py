"""The issue's must-show path on a generated ICRA18 copy: import → data info → train tactile → eval, with the
dataset's own train/test division (`--split icra18`)."""

from __future__ import annotations

import json
import re

from icra18_fixture import write_icra18_fixture

from clothcli.cli.app import run


def test_import_info_train_eval_on_the_dataset_split(tmp_path, capsys):
    fx = write_icra18_fixture(tmp_path / "Data_ICRA18", train_cloths=(3, 7), test_cloths=(12,))
    store = tmp_path / "store"
    assert run(["data", "import-icra18", str(fx.root), "--data", str(store)]) == 0
    capsys.readouterr()

    assert run(["--data", str(store), "data", "info"]) == 0
    shown = [int(g) for g in re.findall(r"^\W*(\d+)\W+icra18\b", capsys.readouterr().out, re.MULTILINE)]
    assert shown == [3, 7, 12]  # one row per imported cloth, garment id = cloth index

    out = store / "models" / "tactile"
    assert run(["--data", str(store), "train", "tactile", "--split", "icra18", "--epochs", "1", "--batch", "4",
                "--workers", "0", "--device", "cpu", "--out", str(out)]) == 0
    split = json.loads((out / "split.json").read_text())
    assert split["method"] == "icra18"
    assert split["test_garments"] == [12] and sorted(split["pool_garments"]) == [3, 7]

    results = tmp_path / "eval.json"
    assert run(["--data", str(store), "eval", str(out), "--workers", "0", "--json", str(results)]) == 0
    assert "Property perception" in capsys.readouterr().out
    [doc] = json.loads(results.read_text())
    usable = [t for t in fx.good if t.status == 1]  # tactile trains on successful trials only
    assert doc["counts"]["test"] == sum(t.cloth == 12 for t in usable)
    assert doc["counts"]["train"] + doc["counts"]["val"] == sum(t.cloth != 12 for t in usable)
    assert 0.0 <= doc["mean_accuracy_unseen"] <= 1.0
