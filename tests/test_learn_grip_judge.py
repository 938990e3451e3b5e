"""The grip judge (learn/grip_judge.py): P(good data) from thirteen global statistics of the network's input
(with the markers kept), three of the contact verdict's touched share per frame and the gel check of the
background, fitted from the reviews when the tactile network trains with its grip-quality head, stored in the
model file, and read by inference in place of the head."""

from __future__ import annotations

import numpy as np
import pytest
from learn_store import make_learn_store

from clothcli.learn.gel_check import reference_backgrounds
from clothcli.learn.grip_judge import (
    CHECKS,
    DYNAMICS,
    FEATURES,
    MIN_PER_CLASS,
    STATS,
    contact_dynamics,
    fit_judge,
    gel_deposit,
    grip_stats,
    judge_features,
    p_good,
)
from clothcli.learn.infer import load_model, predict_iteration
from clothcli.learn.preprocess import TACTILE_SCALE, tactile_input
from clothcli.learn.train import TrainConfig, train
from clothcli.store.catalog import Catalog
from clothcli.store.recording import open_iteration, stored_contact


def test_the_statistics_of_an_imprint():
    x = np.zeros((3, 64, 80), np.float32)
    x[:, 16:48, 20:40] = 40.0 / TACTILE_SCALE  # a 32 × 20 patch, 40 levels brighter in every channel
    stats = dict(zip(STATS, grip_stats(x), strict=True))
    share = 32 * 20 / (64 * 80)
    assert stats["mean_r"] == pytest.approx(40 * share, rel=1e-5) and stats["abs_mean"] == pytest.approx(40 * share)
    assert stats["area_60"] == pytest.approx(share) and stats["area_30"] == pytest.approx(share)
    assert stats["extent_rows"] == pytest.approx(32 / 64) and stats["extent_cols"] == pytest.approx(20 / 80)
    assert stats["centroid_row"] == pytest.approx(31.5 / 64) and stats["gradient"] > 0
    blank = dict(zip(STATS, grip_stats(np.zeros((6, 64, 80), np.float32)), strict=True))  # (a fovea is ignored)
    assert all(v == 0 for v in blank.values())


def test_the_dynamics_of_the_touched_share():
    scores = np.array([0.0, 0.01, 0.05, 0.12, 0.20, 0.26, 0.30, 0.30, 0.29])
    peak, when, rise = contact_dynamics(scores, 7)  # the verdict's frame: the latest of the maximal ones
    assert peak == pytest.approx(0.30) and when == pytest.approx(7 / 8) and rise == pytest.approx(0.30 - 0.20)
    assert contact_dynamics(scores, 1) == pytest.approx([0.01, 1 / 8, 0.01])  # fewer than 3 frames before it
    assert contact_dynamics(np.zeros(0), -1) == [0.0, 0.0, 0.0]
    x = np.zeros((3, 64, 80), np.float32)
    features = judge_features(x, scores, 7)
    assert len(features) == len(FEATURES) == len(STATS) + len(DYNAMICS) + len(CHECKS)
    assert features[len(STATS):len(STATS) + len(DYNAMICS)].tolist() == pytest.approx([0.30, 7 / 8, 0.10])
    assert np.isnan(features[-1]) and judge_features(x, scores, 7, deposit=0.25)[-1] == 0.25  # the gel check


def test_the_fit_is_the_penalised_maximum_likelihood_and_needs_both_classes():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, len(FEATURES))) * rng.uniform(0.5, 20, len(FEATURES))  # unstandardised, as they are
    logit = 1.5 * x[:, 0] / x[:, 0].std() - 1.0 * x[:, 12] / x[:, 12].std() + 0.3
    good = rng.random(400) < 1 / (1 + np.exp(-logit))
    judge = fit_judge(x, good)
    assert judge["n_good"] == good.sum() and judge["n_poor"] == (~good).sum()
    coef = np.asarray(judge["coef"])
    assert coef[0] > 1.0 and coef[12] < -0.6 and np.abs(np.delete(coef, [0, 12])).max() < 0.4
    # at the optimum the gradient of the penalised log-likelihood vanishes
    z = (x - np.asarray(judge["mean"])) / np.asarray(judge["std"])
    p = p_good(judge, x)
    assert np.abs(z.T @ (p - good) + 1.0 * coef).max() < 1e-6 and abs((p - good).sum()) < 1e-6
    assert p_good(judge, x[0]).shape == () and 0 < float(p_good(judge, x[0])) < 1
    few = good.copy()
    few[np.flatnonzero(~good)[MIN_PER_CLASS - 1:]] = True  # only MIN_PER_CLASS - 1 poor grips left
    assert fit_judge(x, few) is None and fit_judge(x[:0], good[:0]) is None
    with pytest.raises(ValueError):
        fit_judge(x[:, :len(STATS)], good)  # columns and names must agree


def test_a_gel_check_that_could_not_be_made_reads_as_the_average():
    """Iterations of a gel without a reference (too few backgrounds, a video) carry NaN: the fit and P(good) read
    it as the column's average, so it neither raises nor lowers P(good)."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(300, len(FEATURES)))
    good = x[:, -1] + 0.5 * rng.normal(size=300) < 0  # a darker background: poor
    x[::4, -1] = np.nan
    judge = fit_judge(x, good)
    assert np.isfinite(judge["coef"]).all() and judge["coef"][-1] < -0.5
    assert judge["mean"][-1] == pytest.approx(np.nanmean(x[:, -1]))
    known = x[1].copy()
    known[-1] = judge["mean"][-1]
    unknown = known.copy()
    unknown[-1] = np.nan
    assert float(p_good(judge, unknown)) == pytest.approx(float(p_good(judge, known)))


def test_a_judge_fitted_on_the_image_statistics_alone_still_reads_them():
    """A model file from before DYNAMICS existed stores a judge over STATS: it reads those columns only."""
    rng = np.random.default_rng(1)
    x = rng.normal(size=(200, len(FEATURES)))
    good = x[:, 0] + 0.5 * rng.normal(size=200) > 0
    old = fit_judge(x[:, :len(STATS)], good, STATS)
    assert old["stats"] == list(STATS)
    assert p_good(old, x) == pytest.approx(p_good(old, np.hstack([x[:, :len(STATS)], 1e3 * x[:, len(STATS):]])))


@pytest.fixture(scope="module")
def reviewed(tmp_path_factory):
    """A learning store in which a reviewer marked some contact iterations invalid: poor grips."""
    return _reviewed(tmp_path_factory.mktemp("judge") / "data")


def _reviewed(path, **store):
    root = make_learn_store(path, n_garments=6, iterations=6, n_frames=12, failed_every=100, **store)
    with Catalog.open(root) as catalog:
        rows = [r for r in catalog.iterations() if r.contact]
        for row in rows[::3]:
            catalog.add_review(row.id, "invalid", source="person", author="test", note="poor contact")
    return root


def test_training_with_the_grip_head_stores_a_judge_that_inference_reads(reviewed, tmp_path, capsys):
    from clothcli.cli.app import run

    assert run(["--data", str(reviewed), "train", "tactile", "--epochs", "1", "--batch", "4", "--threads", "1",
                "--out", str(tmp_path / "m")]) == 0
    model = load_model(tmp_path / "m")
    said = " ".join(capsys.readouterr().out.split())
    assert f"grip judge: fitted on {model.grip_judge['n_good']} good and {model.grip_judge['n_poor']} poor" in said
    judge = model.grip_judge
    assert judge is not None and judge["n_poor"] >= MIN_PER_CLASS and judge["stats"] == list(FEATURES)
    # one reference background per gel of the training iterations: their per-pixel median at the network's input
    backgrounds = _training_backgrounds(reviewed, tmp_path / "m")
    expected = reference_backgrounds(backgrounds, model.input_hw)
    assert expected and sorted(judge["gel_references"]) == sorted(expected)
    for sensor, reference in expected.items():
        assert np.array_equal(np.asarray(judge["gel_references"][sensor]), reference)
    path, features = _contact_features(reviewed, model)
    assert np.isfinite(features[-1])  # the gel of this store has a reference
    prediction = predict_iteration(model, path)
    assert prediction.grip_quality == pytest.approx(float(p_good(judge, features)), abs=1e-12)
    assert prediction.gel_deposit == features[-1]  # inference made the same gel check
    train(reviewed, tmp_path / "paper", TrainConfig(network="tactile", epochs=1, batch=4, threads=1,
                                                    grip_head=False))
    paper = load_model(tmp_path / "paper")
    assert paper.grip_judge is None and predict_iteration(paper, path).grip_quality is None


def test_the_video_networks_judge_reads_its_max_contact_frame(reviewed, tmp_path):
    train(reviewed, tmp_path / "v", TrainConfig(network="video", epochs=1, batch=4, threads=1))
    model = load_model(tmp_path / "v")
    image = load_model(_image_model(reviewed, tmp_path))
    assert model.grip_judge is not None and model.grip_judge["coef"] == pytest.approx(image.grip_judge["coef"])
    path, features = _contact_features(reviewed, model)
    assert predict_iteration(model, path).grip_quality == pytest.approx(float(p_good(model.grip_judge, features)),
                                                                        abs=1e-12)


def test_the_judge_reads_the_markers_a_network_removes(tmp_path):
    """A network that reads its frames with the printed dots removed (the default) has a judge that reads them
    kept: their drag is how a fold's creep shows. A judge from before that choice read the network's input."""
    root = _reviewed(tmp_path / "data", height=96, width=128, dots=True)
    train(root, tmp_path / "m", TrainConfig(network="tactile", epochs=1, batch=4, threads=1))
    model = load_model(tmp_path / "m")
    assert model.markers == "remove" and model.grip_judge["markers"] == "keep"
    path, kept = _contact_features(root, model, "keep")
    _, removed = _contact_features(root, model, "remove")
    assert not np.allclose(kept[:len(STATS)], removed[:len(STATS)])  # (the dots are there, and they matter)
    assert predict_iteration(model, path).grip_quality == pytest.approx(float(p_good(model.grip_judge, kept)),
                                                                        abs=1e-12)
    del model.grip_judge["markers"]  # as a judge saved before it said what it reads
    assert predict_iteration(model, path).grip_quality == pytest.approx(float(p_good(model.grip_judge, removed)),
                                                                        abs=1e-12)


def _contact_features(root, model, markers: str = "keep"):
    """The first contact iteration's path and its FEATURES, computed here from the file (its frames' markers
    kept or removed)."""
    with Catalog.open(root, create=False) as catalog:
        path = root / next(r.path for r in catalog.iterations() if r.contact)
    with open_iteration(path) as h5:
        stored = stored_contact(h5)
        index = stored.max_contact_index
        background = h5["gelsight/background"][()]
        x = tactile_input(h5["gelsight/frames"][index], background, model.input_hw, markers)
        deposit = gel_deposit(model.grip_judge, background, h5["gelsight"].attrs["sensor_id"])
    return path, judge_features(x, stored.frame_scores, index, deposit)


def _training_backgrounds(root, model_dir):
    """(sensor id, background) of the model's training iterations that the judge was fitted on."""
    from clothcli.learn.checkpoint import load_checkpoint
    from clothcli.learn.splits import Split

    split = Split.from_dict(load_checkpoint(model_dir)["split"])
    train_paths = set(split.train_paths)
    out = []
    with Catalog.open(root, create=False) as catalog:
        for row in catalog.iterations():
            if row.path in train_paths:
                with open_iteration(root / row.path) as h5:
                    out.append((h5["gelsight"].attrs["sensor_id"], h5["gelsight/background"][()]))
    return out


def _image_model(root, tmp_path):
    train(root, tmp_path / "i", TrainConfig(network="tactile", epochs=1, batch=4, threads=1))
    return tmp_path / "i"


def test_infer_says_when_the_gel_check_finds_a_deposit(reviewed, tmp_path, capsys):
    """A copy of a recording whose background got a dark spot (as a deposit on the gel makes it): `infer` names
    the check's finding and P(good data); the clean original gets no such line."""
    import shutil

    import h5py

    from clothcli.cli.app import run

    model_dir = _image_model(reviewed, tmp_path)
    path, _ = _contact_features(reviewed, load_model(model_dir))
    smudged = tmp_path / "smudged.h5"
    shutil.copy(path, smudged)
    with h5py.File(smudged, "r+") as h5:
        background = h5["gelsight/background"][()]
        h, w = background.shape[:2]
        background[h // 4:3 * h // 4, w // 4:w // 2] //= 2  # an eighth of the image at half its light
        h5["gelsight/background"][...] = background
    capsys.readouterr()
    assert run(["--data", str(reviewed), "infer", str(path), str(smudged), "--model", str(model_dir)]) == 0
    out = " ".join(capsys.readouterr().out.split())
    assert out.count("P(good data)") == 2 and out.count("gel check:") == 1
    assert "of the gel darker than usual" in out


def test_a_trial_in_memory_is_checked_against_its_own_gel(reviewed, tmp_path):
    """`explore` predicts from the record it just made (`predict_record`): the check reads the record's sensor id,
    on the record's stored verdict and when the frames must be judged again."""
    from clothcli.learn.infer import predict_frames, predict_record
    from clothcli.store.recording import read_iteration

    model = load_model(_image_model(reviewed, tmp_path))
    path, _ = _contact_features(reviewed, model)
    rec = read_iteration(path)
    model.grip_judge["gel_references"] = reference_backgrounds([(rec.sensor_id, rec.background_rgb)] * 5,
                                                               model.input_hw)
    clean = predict_record(model, rec, "trial 1")
    assert clean.gel_deposit == 0.0
    darker = rec.background_rgb.copy()
    darker[: darker.shape[0] // 2] //= 2
    rec.background_rgb = darker
    smudged = predict_record(model, rec, "trial 1")
    assert smudged.gel_deposit == pytest.approx(0.5, abs=0.05) and smudged.grip_quality != clean.grip_quality
    assert predict_frames(model, rec.frames_rgb, darker, "video", rec.sensor_id).gel_deposit == smudged.gel_deposit
    assert predict_frames(model, rec.frames_rgb, darker, "video").gel_deposit is None  # no sensor id: no check
