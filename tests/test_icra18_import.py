"""`clothcli data import-icra18` end to end on a generated copy of the dataset (real mp4, npz, JSON, SQLite,
HDF5): what lands in the store, idempotence, resuming, the tar, the failure cases."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import tarfile
from pathlib import Path

import numpy as np
import pytest
from icra18_fixture import DATASET_LABEL_ORDER, DATASET_TEXTILE_ORDER, write_icra18_fixture, write_icra18_tar

from clothcli.cli.app import run
from clothcli.importers.icra18 import Icra18Importer, session_id_for
from clothcli.importers.icra18.metadata import parse_metadata
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog
from clothcli.store.recording import read_iteration

SCHEMA = load_schema()
TABLES = ("garments", "labels", "sessions", "iterations", "reviews")


@pytest.fixture(scope="module")
def fx(tmp_path_factory):
    return write_icra18_fixture(tmp_path_factory.mktemp("icra18") / "Data_ICRA18")


@pytest.fixture(scope="module")
def imported(fx, tmp_path_factory):
    """One store the read-only tests share: the fixture imported once through the CLI."""
    store = tmp_path_factory.mktemp("store")
    assert run(["data", "import-icra18", str(fx.root), "--data", str(store)]) == 0
    return store


def table_counts(root: Path) -> dict[str, int]:
    with Catalog.open(root) as cat:
        return {t: cat.conn.execute(f"SELECT COUNT(*) FROM {t}").fetchone()[0] for t in TABLES}


def import_into(store: Path, path: Path, jobs: int = 1):
    with Catalog.open(store) as cat:
        return Icra18Importer(cat, SCHEMA).run(path, jobs=jobs)


def test_every_good_trial_becomes_one_indexed_iteration(fx, imported):
    with Catalog.open(imported) as cat:
        rows = {(r.garment_id, r.iteration_index): r for r in cat.iterations()}
        assert set(rows) == {(t.cloth, t.trial) for t in fx.good}
        for t in fx.good:
            row = rows[(t.cloth, t.trial)]
            assert row.session_id == session_id_for(t.cloth)
            assert row.contact == (t.status == 1) and row.effective_valid == (t.status == 1)
            assert row.outcome == ("contact" if t.status == 1 else "slipped")
            assert cat.iteration_path(row).is_file() and row.n_frames == 12
        for cloth in {t.cloth for t in fx.trials}:
            garment = cat.garment(cloth)
            split = next(t.split for t in fx.trials if t.cloth == cloth)
            assert garment["source"] == "icra18" and garment["split"] == split
            sessions = cat.sessions(cloth)
            assert [s["kind"] for s in sessions] == ["import"]
        # the train cloth with missing / corrupt trials is not complete; the others are
        assert cat.session(session_id_for(3))["status"] == "interrupted"
        assert cat.session(session_id_for(7))["status"] == "finished"


def test_labels_land_as_schema_class_names_matching_the_fixture_json(fx, imported):
    doc = json.loads((fx.root / "cloth_metadata.json").read_text())
    with Catalog.open(imported) as cat:
        for cloth_text, raw in doc.items():
            cloth = int(cloth_text)
            rows = {r["property"]: r for r in cat.label_history(cloth)}
            assert set(rows) == set(SCHEMA.keys())
            for position, prop in enumerate(DATASET_LABEL_ORDER):
                row = rows[prop]
                assert (row["kind"], row["author"]) == ("imported", "icra18")
                if prop == "textile_type":  # the JSON's integer, decoded with the dataset's own order
                    assert row["class_key"] == DATASET_TEXTILE_ORDER[raw[position]]
                else:
                    assert row["class_key"] == SCHEMA.get(prop).classes[raw[position]].key
                assert row["class_key"] == fx.labels[cloth][prop]
                assert SCHEMA.get(prop).classes[row["class_index"]].key == row["class_key"]


def test_recordings_hold_the_video_the_patch_and_nan_for_what_the_dataset_lacks(fx, imported):
    with Catalog.open(imported) as cat:
        for t in fx.good:
            rec = read_iteration(cat.iteration_path(cat.iteration(f"{session_id_for(t.cloth)}/{t.trial}")))
            assert rec.frames_rgb.shape == (12, 48, 64, 3) and rec.background_rgb.shape == (48, 64, 3)
            assert np.allclose(rec.frame_time_s, np.arange(12) / 30.0)
            assert np.isnan(rec.gripper_width_mm).all() and np.isnan(rec.gripper_force_n).all()
            assert "not recorded" in rec.attrs["gripper"] and rec.attrs["source"] == "icra18"
            assert rec.attrs["split"] == t.split and int(rec.attrs["status"]) == t.status
            assert np.linalg.norm(rec.grip_point_m - np.array(t.grip_world_m)) < 0.004
            assert rec.gripper_yaw_rad == pytest.approx(t.yaw_rad, abs=1e-6)
            n = rec.depth_patch_m.shape[0]
            assert rec.depth_patch_size_m == pytest.approx(0.11)
            assert float(np.nanmax(rec.depth_patch_m[n // 2 - 2:n // 2 + 2])) == pytest.approx(0.02, abs=0.002)
            assert rec.depth_image_m.shape == (424, 512)
            assert rec.started_at.startswith("2017-09-")


def test_missing_and_corrupt_trials_are_reported_and_skipped(fx, imported, capsys):
    store = imported.parent / "again"
    assert run(["data", "import-icra18", str(fx.root), "--data", str(store)]) == 0
    out = capsys.readouterr().out
    assert "3 problem(s)" in out
    assert "trial folder Data/3/3 is missing" in out
    assert "GelSight_video.mp4 cannot be opened" in out
    assert "unreadable npz" in out


def test_importing_twice_adds_nothing(fx, imported):
    before = table_counts(imported)
    report = import_into(imported, fx.root)
    assert table_counts(imported) == before
    assert (report.imported, report.already_imported, report.labels_written, report.garments_created) == (
        0, len(fx.good), 0, 0)


def test_resume_indexes_a_file_without_row_and_converts_a_trial_without_file(fx, tmp_path):
    store = tmp_path / "store"
    import_into(store, fx.root)
    with Catalog.open(store) as cat:
        rows = cat.iterations()
        kept, lost = rows[0], rows[1]
        kept_path, lost_path = cat.iteration_path(kept), cat.iteration_path(lost)
        cat.remove_iteration_index(kept.id)  # a crash between writing the file and indexing it
        cat.remove_iteration_index(lost.id)
    lost_path.unlink()  # ... and one before its file was finished, leaving a partial behind
    gone = subprocess.Popen(["true"])
    gone.wait()  # a writer process that no longer exists
    partial = lost_path.with_name(f".{lost_path.name}.{gone.pid}.partial")
    live = kept_path.with_name(f".{kept_path.name}.{os.getpid()}.partial")  # another import writing now
    live.write_bytes(b"in flight")
    partial.write_bytes(b"half")
    mtime = kept_path.stat().st_mtime_ns
    report = import_into(store, fx.root)
    assert report.imported == 1 and report.already_imported == len(fx.good) - 1
    assert kept_path.stat().st_mtime_ns == mtime and lost_path.is_file() and not partial.exists()
    assert live.exists()
    with Catalog.open(store) as cat:
        assert len(cat.iterations()) == len(fx.good)


def test_train_data_json_naming_gives_the_same_store(tmp_path, imported):
    fx2 = write_icra18_fixture(tmp_path / "ds", naming="data")
    assert (fx2.root / "train_data.json").exists() and not (fx2.root / "train_metadata.json").exists()
    store = tmp_path / "store"
    report = import_into(store, fx2.root)
    assert report.imported == len(fx2.good)
    assert table_counts(store) == table_counts(imported)


def test_the_tar_imports_with_worker_processes_like_the_folder(fx, imported, tmp_path):
    tar = write_icra18_tar(fx.root, tmp_path / "Data_ICRA18.tar")
    store = tmp_path / "store"
    report = import_into(store, tar, jobs=2)
    assert report.imported == len(fx.good) and len(report.problems) == 3
    assert table_counts(store) == table_counts(imported)
    with Catalog.open(store) as a, Catalog.open(imported) as b:
        for row in b.iterations():
            mine = read_iteration(a.iteration_path(a.iteration(row.ref)))
            theirs = read_iteration(b.iteration_path(row))
            assert np.array_equal(mine.frames_rgb, theirs.frames_rgb)
            assert np.array_equal(mine.depth_patch_m, theirs.depth_patch_m, equal_nan=True)
    assert not list(Path(os.environ.get("TMPDIR", "/tmp")).glob("clothcli-icra18-*/GelSight_video.mp4"))


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_bad_paths_and_archives_are_one_line_errors(tmp_path, capsys, fx):
    store = tmp_path / "store"
    assert run(["data", "import-icra18", str(tmp_path / "nope"), "--data", str(store)]) == 1
    assert "no such folder or file" in _one_line_error(capsys)
    gz = tmp_path / "Data_ICRA18.tar.gz"
    with tarfile.open(gz, "w:gz") as t:
        t.add(fx.root / "cloth_metadata.json", arcname="cloth_metadata.json")
    assert run(["data", "import-icra18", str(gz), "--data", str(store)]) == 1
    assert "not an uncompressed tar" in _one_line_error(capsys)
    empty = tmp_path / "empty"
    empty.mkdir()
    assert run(["data", "import-icra18", str(empty), "--data", str(store)]) == 1
    assert "no cloth_metadata.json" in _one_line_error(capsys)


def test_malformed_metadata_is_one_line_naming_the_file(tmp_path, capsys, fx):
    ds = tmp_path / "ds"
    (ds / "Data").mkdir(parents=True)
    shutil.copy(fx.root / "cloth_metadata.json", ds)
    (ds / "train_metadata.json").write_text("[{broken")
    assert run(["data", "import-icra18", str(ds), "--data", str(tmp_path / "s")]) == 1
    assert "train_metadata.json: not valid JSON" in _one_line_error(capsys)
    (ds / "train_metadata.json").unlink()
    assert run(["data", "import-icra18", str(ds), "--data", str(tmp_path / "s")]) == 1
    assert "no split file found" in _one_line_error(capsys)


def test_a_garment_id_taken_by_other_data_stops_the_import_before_any_write(fx, tmp_path, capsys):
    store = tmp_path / "store"
    with Catalog.open(store) as cat:
        cat.ensure_garment(7, source="sim", sim_seed=1)
    before = table_counts(store)
    assert run(["data", "import-icra18", str(fx.root), "--data", str(store)]) == 1
    assert "garment 7 already exists" in _one_line_error(capsys)
    assert table_counts(store) == before
    assert run(["data", "import-icra18", str(fx.root), "--data", str(store), "--garment-offset", "1000"]) == 0
    with Catalog.open(store) as cat:
        assert cat.garment(1007)["source"] == "icra18" and cat.garment(7)["source"] == "sim"
        assert {r.garment_id for r in cat.iterations()} == {1003, 1007, 1012}


def test_bad_metadata_entries_are_problems_not_failures():
    entries = [
        {"cloth_index": 1, "trial_index": 0, "status": 1},
        {"cloth_index": 1, "trial_index": 0, "status": -1},  # listed twice
        {"cloth_index": "x", "trial_index": 1, "status": 1},
        {"cloth_index": 1, "trial_index": 2, "status": 0},
        "not an entry",
    ]
    meta = parse_metadata({"cloth_metadata.json": {"1": [0] * 11, "2": [0] * 11},
                           "train_metadata.json": entries,
                           "test_data.json": {"data": [{"cloth_index": 1, "trial_index": 5, "status": 1},
                                                       {"cloth_index": "2", "trial_index": "0", "status": -1}]}})
    assert [(e.cloth, e.trial, e.status, e.split) for e in meta.entries] == [
        (1, 0, 1, "train"), (1, 5, 1, "train"), (2, 0, -1, "test")]
    reasons = " | ".join(p.reason for p in meta.problems)
    for part in ("listed again", "not a non-negative integer", "status 0", "not a mapping", "both splits"):
        assert part in reasons
    assert meta.split_files == {"train": "train_metadata.json", "test": "test_data.json"}


def test_an_import_killed_midway_resumes_to_the_complete_store(tmp_path):
    """A real `clothcli` process, SIGKILLed as soon as its first iteration file lands, then run again."""
    import signal
    import sys
    import time

    fx = write_icra18_fixture(tmp_path / "ds", train_cloths=(1, 2), test_cloths=(4,), trials_per_cloth=4,
                              broken=False)
    store = tmp_path / "store"
    cli = [str(Path(sys.executable).with_name("clothcli")), "data", "import-icra18", str(fx.root), "--data", str(store)]
    proc = subprocess.Popen(cli, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while proc.poll() is None and not list(store.glob("recordings/*/*/iter_*.h5")) and time.monotonic() < deadline:
        time.sleep(0.005)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert subprocess.run(cli, capture_output=True).returncode == 0
    with Catalog.open(store) as cat:
        rows = cat.iterations()
        assert sorted((r.garment_id, r.iteration_index) for r in rows) == sorted((t.cloth, t.trial) for t in fx.good)
        for row in rows:
            assert read_iteration(cat.iteration_path(row), frames=False).n_frames == 0  # readable, format-checked
        assert {s["status"] for s in cat.sessions()} == {"finished"}
    assert not list(store.glob("recordings/*/*/.*.partial"))


def test_a_cloth_with_bad_or_no_labels_is_imported_unlabelled_and_reported(tmp_path):
    fx = write_icra18_fixture(tmp_path / "ds", train_cloths=(1,), test_cloths=(2,), trials_per_cloth=1,
                              broken=False)
    doc = json.loads((fx.root / "cloth_metadata.json").read_text())
    doc["1"][0] = 9  # fuzziness has 4 classes
    del doc["2"]
    (fx.root / "cloth_metadata.json").write_text(json.dumps(doc))
    store = tmp_path / "store"
    report = import_into(store, fx.root)
    assert report.imported == 2
    reasons = {p.where: p.reason for p in report.problems}
    assert "fuzziness: 9 is outside" in reasons["cloth 1"] and "no labels" in reasons["cloth 2"]
    with Catalog.open(store) as cat:
        assert cat.label_history(1) == [] and cat.label_history(2) == []


def test_a_truncated_tar_imports_what_precedes_the_cut_and_reports_the_rest(fx, tmp_path):
    tar = write_icra18_tar(fx.root, tmp_path / "Data_ICRA18.tar")
    cut = tmp_path / "cut.tar"
    cut.write_bytes(tar.read_bytes()[: int(tar.stat().st_size * 0.6)])
    report = import_into(tmp_path / "store", cut)
    reasons = [p.reason for p in report.problems]
    assert any("damaged or truncated" in r for r in reasons)
    assert 0 < report.imported < len(fx.good)
    assert report.imported + report.not_imported == report.trials_listed == len(fx.trials)
    assert len(report.problems) >= report.not_imported  # every trial not imported has its row in the table


def test_imported_recordings_carry_their_per_frame_contact_measure(fx, imported):
    """Issue 14: imported files hold the contact measure of every frame, so training never scans them."""
    from clothcli.perception.contact import VERDICT_VERSION, judge_contact

    with Catalog.open(imported) as cat:
        for t in fx.good:
            rec = read_iteration(cat.iteration_path(cat.iteration(f"{session_id_for(t.cloth)}/{t.trial}")))
            verdict = judge_contact(rec.frames_rgb, rec.background_rgb)
            assert rec.verdict_version == VERDICT_VERSION and rec.max_contact_index == verdict.max_contact_index
            np.testing.assert_allclose(rec.frame_scores, verdict.frame_scores)
