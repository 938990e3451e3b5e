"""Training each network a few epochs on a tiny learnable store: the loss falls, checkpoints round-trip,
training resumes after an interruption exactly where it stopped."""

from __future__ import annotations

import csv

import pytest
import torch
from learn_store import make_learn_store

from clothcli.errors import ClothError, ModelError
from clothcli.learn.checkpoint import load_checkpoint, model_from_checkpoint
from clothcli.learn.datasets import collect_samples, make_dataset, prepare_samples
from clothcli.learn.train import TrainConfig, train
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog


@pytest.fixture(scope="module")
def store(tmp_path_factory):
    return make_learn_store(tmp_path_factory.mktemp("learn") / "data")


def _config(network: str, epochs: int, **kw) -> TrainConfig:
    return TrainConfig(network, epochs=epochs, batch=8, lr=0.01, workers=0, device="cpu", seed=1, **kw)


@pytest.mark.parametrize("network", ["tactile", "video", "depth"])
def test_loss_falls_and_checkpoint_round_trips(store, tmp_path, network):
    result = train(store, tmp_path / network, _config(network, epochs=8))
    losses = [row["train_loss"] for row in result.history]
    assert len(losses) == 8
    assert losses[-1] < 0.8 * losses[0]
    doc = load_checkpoint(result.checkpoint)
    assert doc["network"] == network and doc["epoch"] == 7
    assert doc["schema"]["schema_hash"] == load_schema().content_hash
    assert doc["split"]["test_garments"] and doc["split"]["val_paths"]
    assert doc["history"] == result.history and doc["config"]["seed"] == 1
    model = model_from_checkpoint(doc)
    for key, value in model.state_dict().items():
        assert torch.equal(value, doc["model_state"][key]), key
    with (tmp_path / network / "metrics.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["epoch"]) for r in rows] == list(range(1, 9))
    assert float(rows[-1]["train_loss"]) == pytest.approx(losses[-1])


def test_resume_continues_to_the_same_weights(store, tmp_path):
    """Interrupted after 2 of 4 epochs and resumed == trained 4 epochs straight (RNG and optimizer restored)."""
    straight = train(store, tmp_path / "straight", _config("tactile", epochs=4))
    train(store, tmp_path / "resumed", _config("tactile", epochs=2))
    resumed = train(store, tmp_path / "resumed", _config("tactile", epochs=4), resume=True)
    assert [r["epoch"] for r in resumed.history] == [1, 2, 3, 4]
    with (tmp_path / "resumed" / "metrics.csv").open() as fh:
        assert [int(r["epoch"]) for r in csv.DictReader(fh)] == [1, 2, 3, 4]
    a = load_checkpoint(straight.checkpoint)["model_state"]
    b = load_checkpoint(resumed.checkpoint)["model_state"]
    for key in a:
        assert torch.allclose(a[key].float(), b[key].float(), atol=1e-5), key


def test_training_refuses_to_overwrite_or_mix(store, tmp_path):
    train(store, tmp_path / "m", _config("depth", epochs=1))
    with pytest.raises(ModelError, match="pass --resume"):
        train(store, tmp_path / "m", _config("depth", epochs=2))
    with pytest.raises(ModelError, match="is a compact depth model"):
        train(store, tmp_path / "m", _config("tactile", epochs=2), resume=True)
    with pytest.raises(ModelError, match="no checkpoint"):
        train(store, tmp_path / "nothing", _config("depth", epochs=2), resume=True)
    with pytest.raises(ClothError, match="unknown network"):
        train(store, tmp_path / "x", _config("smell", epochs=1))
    with pytest.raises(ClothError, match="no catalog"):
        train(tmp_path / "empty", tmp_path / "x", _config("tactile", epochs=1))


def test_unlabelled_store_is_one_clear_error(tmp_path):
    root = make_learn_store(tmp_path / "data", n_garments=2, iterations=2, label=False)
    with pytest.raises(ClothError, match="labelled garments"):
        train(root, tmp_path / "m", _config("tactile", epochs=1))


def test_tactile_dataset_masks_missing_labels_and_uses_valid_iterations_only(store, tmp_path):
    schema = load_schema()
    with Catalog.open(store) as catalog:
        rows = catalog.iterations()
        samples = collect_samples(catalog, schema, "tactile")
    assert len(samples) == sum(r.effective_valid for r in rows) < len(rows)
    partial = [s.__class__(s.path, s.garment_id, s.success, (s.targets[0],) + (-1,) * 10) for s in samples[:2]]
    for use_cache in (True, False):
        prepared = prepare_samples(store, "video", partial, (16, 20), use_cache)
        x, t = make_dataset("video", store, partial, prepared.cache, (16, 20), True, 0)[0]
        assert x.shape == (9, 3, 16, 20) and t.tolist()[1:] == [-1] * 10
