"""Models know where their split came from: the test-garment hash in the model file, `train --pretrained`
and `explore --evaluate` refusing models whose splits disagree on the unseen garments, and `--split-file`
naming garments that are not in the catalog."""

from __future__ import annotations

import json

import pytest
import torch
from explore_store import shared_store
from learn_store import make_learn_store

from clothcli.cli.app import run
from clothcli.learn.checkpoint import CHECKPOINT_FILE, TEST_HASH_KEY
from clothcli.learn.splits import Split, garment_set_hash

TRAIN = ["--epochs", "1", "--batch", "8", "--workers", "0", "--device", "cpu"]


def split_file(path, test, pool):
    Split("file", 0, list(pool), list(test), []).save(path)
    return path


def one_error_line(capsys, code: int) -> str:
    err = capsys.readouterr().err
    assert code != 0 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err.strip()


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    base = tmp_path_factory.mktemp("provenance")
    root = make_learn_store(base / "data", n_garments=6, iterations=4, n_frames=9)
    first = split_file(base / "split_a.json", test=[0, 1], pool=[2, 3, 4, 5])
    out = base / "tactile_a"
    assert run(["--data", str(root), "train", "tactile", *TRAIN, "--split-file", str(first), "--out", str(out)]) == 0
    return root, base, out


def test_the_model_stores_the_hash_of_its_test_garments(store):
    _, _, out = store
    doc = torch.load(out / CHECKPOINT_FILE, weights_only=True)
    assert doc[TEST_HASH_KEY] == garment_set_hash([1, 0]) == garment_set_hash([0, 1])
    assert doc[TEST_HASH_KEY] != garment_set_hash([0, 2])
    assert sorted(doc["split"]["test_garments"]) == [0, 1]


def test_pretrained_from_a_model_of_another_split_is_refused_naming_the_garments(store, capsys):
    root, base, first = store
    other = split_file(base / "split_b.json", test=[2, 3], pool=[0, 1, 4, 5])
    code = run(["--data", str(root), "train", "video", *TRAIN, "--split-file", str(other), "--pretrained",
                str(first / CHECKPOINT_FILE), "--out", str(base / "video_b")])
    line = one_error_line(capsys, code)
    assert "its test garments 0, 1 are in this training pool" in line
    assert "it trained on garments 2, 3 that this split holds out as unseen" in line
    assert not (base / "video_b" / CHECKPOINT_FILE).exists()


def test_pretrained_on_the_same_split_is_accepted(store, capsys):
    root, base, first = store
    code = run(["--data", str(root), "train", "video", *TRAIN, "--split-file", str(first / "split.json"),
                "--pretrained", str(first / CHECKPOINT_FILE), "--out", str(base / "video_a")])
    assert code == 0, capsys.readouterr().err


def test_a_split_file_naming_unknown_garments_is_refused(store, tmp_path, capsys):
    root, _, _ = store
    bad = split_file(tmp_path / "split.json", test=[0, 98], pool=[1, 2, 3, 4, 5, 99])
    code = run(["--data", str(root), "train", "tactile", *TRAIN, "--split-file", str(bad), "--out",
                str(tmp_path / "m")])
    line = one_error_line(capsys, code)
    assert f"--split-file {bad}: garments 98, 99 are not in the catalog" in line


def test_explore_evaluate_refuses_a_depth_model_trained_on_the_tactile_models_test_garments(tmp_path_factory,
                                                                                          tmp_path, capsys):
    built = shared_store(tmp_path_factory)
    store = built.copy(tmp_path)
    tactile_split = json.loads((built.tactile.parent / "split.json").read_text())
    unseen = sorted(tactile_split["test_garments"])
    seen = sorted(tactile_split["pool_garments"])
    assert unseen and seen
    leaky = split_file(tmp_path / "leaky.json", test=seen[:1], pool=unseen + seen[1:])
    depth = tmp_path / "depth_leaky"
    assert run(["--data", str(store.root), "train", "depth", *TRAIN, "--split-file", str(leaky),
                "--out", str(depth)]) == 0
    capsys.readouterr()
    code = run(["--data", str(store.root), "explore", "--evaluate", "--garments", "test", "--repeats", "1",
                "--max-trials", "1", "--rig", str(store.rig), "--tactile-model", str(built.tactile),
                "--depth-model", str(depth / CHECKPOINT_FILE)])
    line = one_error_line(capsys, code)
    assert f"it trained on garments {', '.join(map(str, unseen))}, which the tactile model holds out" in line
