"""`clothcli train / eval / infer` end to end on a tiny store, and every user error as one line."""

from __future__ import annotations

import dataclasses
import json

import cv2
import numpy as np
import pytest
import torch
from factories import make_record
from learn_store import make_learn_store

from clothcli.cli.app import run
from clothcli.errors import ModelError, RecordingError
from clothcli.learn.checkpoint import CHECKPOINT_FILE
from clothcli.learn.infer import CONFIDENCE_THRESHOLD, Prediction, load_model, predict_frames, score_patches
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A store and three models trained through the CLI (2 epochs each)."""
    base = tmp_path_factory.mktemp("cli")
    root = make_learn_store(base / "data")
    models = {}
    for network in ("tactile", "video", "depth"):
        out = base / network
        code = run(["--data", str(root), "train", network, "--epochs", "2", "--batch", "8", "--workers", "0",
                    "--device", "cpu", "--out", str(out), "--seed", "3"])
        assert code == 0
        models[network] = out
    return root, models


def _labelled_counts(root, model_dir) -> dict[str, int]:
    """Iterations each set of a tactile model's split scores: the effectively valid ones (all labelled here)."""
    split = json.loads((model_dir / "split.json").read_text())
    with Catalog.open(root) as catalog:
        rows = [r for r in catalog.iterations() if r.effective_valid and r.n_frames > 0]
    return {"seen": sum(r.path in set(split["val_paths"]) for r in rows),
            "unseen": sum(r.garment_id in set(split["test_garments"]) for r in rows)}


def _first_iteration(root):
    with Catalog.open(root) as catalog:
        return root / next(r.path for r in catalog.iterations() if r.effective_valid)


def test_eval_writes_table_two_as_json_markdown_and_png(trained, tmp_path, capsys):
    root, models = trained
    js, md, png = tmp_path / "t.json", tmp_path / "t.md", tmp_path / "t.png"
    code = run(["--data", str(root), "eval", str(models["tactile"]), str(models["video"]), "--json", str(js),
                "--markdown", str(md), "--png", str(png), "--workers", "0", "--confusion"])
    assert code == 0
    doc = json.loads(js.read_text())
    assert [d["input"] for d in doc] == ["image", "video"]
    schema = load_schema()
    for d, network in zip(doc, ("tactile", "video"), strict=True):
        assert [s["key"] for s in d["scores"]["unseen"]] == schema.keys()
        assert d["chance"]["textile_type"] == pytest.approx(0.05)
        expected_n = _labelled_counts(root, models[network])
        for set_name in ("seen", "unseen"):
            for s in d["scores"][set_name]:
                confusion = np.array(s["confusion"])
                assert s["n"] == confusion.sum() == expected_n[set_name] > 0  # every labelled iteration of the set
                assert s["accuracy"] == pytest.approx(np.trace(confusion) / s["n"])
                assert s["majority"] == pytest.approx(confusion.sum(1).max() / s["n"])
            accuracies = [s["accuracy"] for s in d["scores"][set_name]]
            assert d[f"mean_accuracy_{set_name}"] == pytest.approx(np.mean(accuracies))
        assert d["counts"]["test"] == expected_n["unseen"] and d["counts"]["val"] == expected_n["seen"]
    text = md.read_text()
    assert "| Property | Chance | Seen image | Seen video | Unseen image | Unseen video |" in text
    assert "Washing method" in text
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Property perception" in capsys.readouterr().out


def test_eval_depth_reports_success_rates(trained, tmp_path):
    root, models = trained
    js = tmp_path / "d.json"
    assert run(["--data", str(root), "eval", str(models["depth"]), "--json", str(js), "--workers", "0",
                "--png", str(tmp_path / "d.png")]) == 0
    grip = json.loads(js.read_text())[0]["grip"]
    split = json.loads((models["depth"] / "split.json").read_text())
    with Catalog.open(root) as catalog:
        rows = catalog.iterations()
    sets = {"seen": [r for r in rows if r.path in set(split["val_paths"])],
            "unseen": [r for r in rows if r.garment_id in set(split["test_garments"])]}
    for set_name, members in sets.items():
        g = grip[set_name]
        assert g["chance"] == 0.5 and g["n"] == len(members) > 0
        assert g["random_choice"] == pytest.approx(np.mean([r.effective_valid for r in members]))


def test_infer_one_recording_prints_all_eleven_properties(trained, capsys):
    root, models = trained
    path = _first_iteration(root)
    assert run(["--data", str(root), "infer", str(path), "--model", str(models["tactile"]), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    pred = doc[0]["predictions"][0]
    schema = load_schema()
    assert [p["key"] for p in pred["properties"]] == schema.keys()
    for p in pred["properties"]:
        assert p["class_name"] == schema.get(p["key"]).classes[p["class_index"]].name
        assert p["probability"] == pytest.approx(max(p["probabilities"]))
        assert sum(p["probabilities"]) == pytest.approx(1.0, abs=1e-4)
    washing = next(p for p in pred["properties"] if p["key"] == "washing_method")
    assert pred["confident"] == (washing["probability"] >= CONFIDENCE_THRESHOLD)
    assert run(["--data", str(root), "infer", str(path), "--model", str(models["video"])]) == 0
    assert "Washing method" in capsys.readouterr().out


def test_infer_session_folder_combines_its_iterations(trained, capsys):
    root, models = trained
    folder = _first_iteration(root).parent
    assert run(["--data", str(root), "infer", str(folder), "--model", str(models["tactile"]), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)[0]
    assert doc["kind"] == "session" and len(doc["predictions"]) == 5
    assert doc["combined"]["combined_from"] == sum(1 for p in doc["predictions"] if p["contact"])
    for p in doc["combined"]["properties"]:
        assert sum(p["probabilities"]) == pytest.approx(1.0, abs=1e-6)


def test_infer_video_file_with_and_without_background(trained, tmp_path, capsys):
    root, models = trained
    rec = make_record(n_frames=12)
    video = tmp_path / "press.avi"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 30, (64, 48))
    for frame in rec.frames_rgb:
        writer.write(cv2.cvtColor(frame, cv2.COLOR_RGB2BGR))
    writer.release()
    bg = tmp_path / "bg.png"
    cv2.imwrite(str(bg), cv2.cvtColor(rec.background_rgb, cv2.COLOR_RGB2BGR))
    for extra in ([], ["--background", str(bg)]):
        assert run(["--data", str(root), "infer", str(video), "--model", str(models["tactile"]), "--json", *extra]) == 0
        doc = json.loads(capsys.readouterr().out)[0]
        assert doc["kind"] == "video" and len(doc["predictions"][0]["properties"]) == 11
        assert doc["predictions"][0]["n_frames"] == 12


def test_library_functions_for_the_explorer(trained):
    root, models = trained
    tactile = load_model(models["tactile"])
    rec = make_record(n_frames=8)
    pred = predict_frames(tactile, rec.frames_rgb, rec.background_rgb)
    assert pred.contact and len(pred.properties) == 11
    washing = pred.get("washing_method")
    assert washing.probability == pytest.approx(max(washing.probabilities))
    assert pred.confident == (washing.probability >= CONFIDENCE_THRESHOLD)
    for p, expected in ((CONFIDENCE_THRESHOLD - 0.01, False), (CONFIDENCE_THRESHOLD, True)):
        doubtful = dataclasses.replace(washing, probability=p)
        others = [q for q in pred.properties if q.key != "washing_method"]
        assert Prediction(pred.source, [*others, doubtful]).confident is expected
    depth = load_model(models["depth"])
    scores = score_patches(depth, [rec.depth_patch_m, rec.depth_patch_m * float("nan")])
    assert scores.shape == (2,) and ((scores >= 0) & (scores <= 1)).all()
    with pytest.raises(ModelError, match="needs a depth model"):
        score_patches(tactile, [rec.depth_patch_m])
    with pytest.raises(ModelError, match="tactile prediction needs"):
        predict_frames(depth, rec.frames_rgb, rec.background_rgb)
    with pytest.raises(RecordingError, match="same sensor"):
        predict_frames(tactile, rec.frames_rgb, rec.background_rgb[:10])


def test_infer_with_a_depth_model_scores_the_grip(trained, capsys):
    root, models = trained
    assert run(["infer", str(_first_iteration(root)), "--model", str(models["depth"]), "--json"]) == 0
    (prop,) = json.loads(capsys.readouterr().out)[0]["predictions"][0]["properties"]
    assert prop["key"] == "grip_success" and prop["class_name"] in ("fail", "success")


def _one_error_line(capsys, code, needle):
    err = capsys.readouterr().err
    assert code != 0
    assert needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1, err


def test_infer_errors_are_one_line(trained, tmp_path, capsys):
    root, models = trained
    junk = tmp_path / "notes.h5"
    junk.write_text("not a recording")
    _one_error_line(capsys, run(["infer", str(junk), "--model", str(models["tactile"])]), "not a readable HDF5")
    broken_video = tmp_path / "broken.mp4"
    broken_video.write_bytes(b"\x00" * 100)
    _one_error_line(capsys, run(["infer", str(broken_video), "--model", str(models["tactile"])]),
                    "not a readable video")
    _one_error_line(capsys, run(["infer", str(tmp_path), "--model", str(models["tactile"])]), "no iteration files")
    _one_error_line(capsys, run(["infer", str(junk), "--model", str(tmp_path / "none")]), "no such model")
    _one_error_line(capsys, run(["infer", str(_first_iteration(root)), "--model", str(junk)]),
                    "not a clothcli model file")
    doc = torch.load(models["tactile"] / CHECKPOINT_FILE, weights_only=True)
    doc["schema"]["schema_hash"] = "0123456789abcdef"
    other = tmp_path / "other_schema.pt"
    torch.save(doc, other)
    _one_error_line(capsys, run(["infer", str(_first_iteration(root)), "--model", str(other)]),
                    "was trained under schema")
    _one_error_line(capsys, run(["infer", str(_first_iteration(root)), "--model", str(models["tactile"]),
                                 "--combine", "vote"]), "--combine")


def test_train_and_eval_errors_are_one_line(trained, tmp_path, capsys):
    root, models = trained
    base = ["--data", str(root)]
    _one_error_line(capsys, run([*base, "train", "smell", "--out", str(tmp_path / "x")]), "unknown network")
    _one_error_line(capsys, run([*base, "train", "tactile", "--arch", "resnet", "--out", str(tmp_path / "x")]),
                    "unknown architecture")
    _one_error_line(capsys, run([*base, "train", "tactile", "--out", str(models["tactile"])]), "pass --resume")
    _one_error_line(capsys, run([*base, "train", "tactile", "--markers", "blur", "--out", str(tmp_path / "x")]),
                    "--markers 'blur': choose remove | keep")
    _one_error_line(capsys, run([*base, "train", "tactile", "--markers", "keep", "--resume", "--epochs", "3",
                                 "--out", str(models["tactile"])]), "was trained with --markers remove")
    _one_error_line(capsys, run([*base, "data", "cache", "--markers", "blur"]), "--markers 'blur'")
    _one_error_line(capsys, run([*base, "train", "tactile", "--split", "icra18", "--workers", "0",
                                 "--out", str(tmp_path / "y")]), "no train/test split")
    _one_error_line(capsys, run(["--data", str(tmp_path / "nothing"), "train", "depth"]), "no catalog")
    _one_error_line(capsys, run([*base, "train", "tactile", "--device", "cuda", "--out", str(tmp_path / "z")]),
                    "no CUDA device")
    _one_error_line(capsys, run([*base, "eval", str(tmp_path / "none")]), "no such model")


def test_a_model_says_what_it_did_with_the_markers(trained, tmp_path, capsys):
    """New models remove the printed dots (and say so); a model from before the choice kept them, and is still
    read as it was trained."""
    root, models = trained
    doc = torch.load(models["tactile"] / CHECKPOINT_FILE, weights_only=False)
    assert doc["markers"] == "remove" and load_model(models["tactile"]).markers == "remove"
    del doc["markers"]
    old = tmp_path / "before_markers.pt"
    torch.save(doc, old)
    assert load_model(old).markers == "keep"
    recording = str(_first_iteration(root))
    assert run(["infer", recording, "--model", str(old)]) == 0
    assert run(["infer", recording, "--model", str(models["tactile"])]) == 0
