"""`clothcli show ITER --rerun FILE.rrd`: the recording read back with rerun's own reader (rerun.chunk.RrdReader)."""

from __future__ import annotations

import builtins
from pathlib import Path

import cv2
import numpy as np
import pytest
from review_fixtures import SESSION_ID, build_dataset

from clothcli.cli.app import run
from clothcli.perception.contact import judge_contact
from clothcli.store.recording import read_iteration

rr = pytest.importorskip("rerun", reason="rerun-sdk (clothcli[viz], part of the dev extra) is not installed")

STREAMS = {"gelsight/frame", "gelsight/background", "gelsight/change_at_max_contact", "gripper/width_mm",
           "gripper/force_n", "contact/touched_share_pct", "contact/threshold_pct", "depth/patch",
           "depth/patch/grip_point", "depth/patch/closing_axis", "depth/patch/candidates", "world/candidates",
           "world/grip_point", "world/closing_axis", "world/depth_patch", "attributes"}


def _read(path: Path) -> dict[str, list]:
    """Entity path -> its chunks' record batches, from rerun's own reader."""
    out: dict[str, list] = {}
    for chunk in rr.chunk.RrdReader(path).stream():
        out.setdefault(chunk.entity_path.lstrip("/"), []).append(chunk.to_record_batch())
    return out


def _rows(batches: list, name: str) -> list:
    """One value per logged row: a timeline in seconds (durations) or as is, a component's instance list."""
    import pyarrow as pa

    values = []
    for batch in batches:
        column = batch.column(batch.schema.get_field_index(name))
        if pa.types.is_duration(column.type):
            values += [v / 1e9 for v in column.cast(pa.int64()).to_pylist()]
        else:
            values += column.to_pylist()
    return values


def _mono(batches: list, name: str) -> list:
    """A component logged once per row (a scalar, an image buffer): the row's single instance."""
    return [row[0] for row in _rows(batches, name)]


def test_one_iteration_with_every_stream_on_the_closure_time_axis(tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    ids = build_dataset(tmp_path / "data", n=2)
    out = tmp_path / "one.rrd"
    assert run(["--data", str(tmp_path / "data"), "show", str(ids[0]), "--rerun", str(out)]) == 0
    assert f"in {out}" in capsys.readouterr().out
    rec = read_iteration(tmp_path / "data" / "recordings" / "g0042" / SESSION_ID / "iter_0000.h5")
    streams = _read(out)
    assert STREAMS <= set(streams), STREAMS - set(streams)

    frames = streams["gelsight/frame"]
    np.testing.assert_allclose(_rows(frames, "closure_time"), rec.frame_time_s, atol=1e-6)
    assert _rows(frames, "frame") == list(range(rec.n_frames))
    buffers = _mono(frames, "Image:buffer")
    np.testing.assert_array_equal(np.asarray(buffers[3], np.uint8).reshape(rec.frames_rgb[3].shape), rec.frames_rgb[3])
    for entity, values in (("gripper/width_mm", rec.gripper_width_mm), ("gripper/force_n", rec.gripper_force_n)):
        np.testing.assert_allclose(_rows(streams[entity], "closure_time"), rec.frame_time_s, atol=1e-6)
        np.testing.assert_allclose(_mono(streams[entity], "Scalars:scalars"), values, rtol=1e-6)
    verdict = judge_contact(rec.frames_rgb, rec.background_rgb)
    np.testing.assert_allclose(_mono(streams["contact/touched_share_pct"], "Scalars:scalars"),
                               100 * verdict.frame_scores, atol=1e-4)
    (change_time,) = _rows(streams["gelsight/change_at_max_contact"], "closure_time")
    assert change_time == pytest.approx(rec.frame_time_s[verdict.max_contact_index])

    (depth,) = _mono(streams["depth/patch"], "DepthImage:buffer")
    patch = np.frombuffer(np.asarray(depth, np.uint8).tobytes(), np.float32).reshape(rec.depth_patch_m.shape)
    np.testing.assert_allclose(patch, np.flipud(rec.depth_patch_m))  # +y up, as on the contact sheet
    (grip_uv,) = _rows(streams["depth/patch/grip_point"], "Points2D:positions")
    np.testing.assert_allclose(grip_uv, [[32.0, 32.0]])  # the grip point is the patch centre
    (axis,) = _mono(streams["depth/patch/closing_axis"], "LineStrips2D:strips")
    direction = np.subtract(axis[1], axis[0])
    assert np.arctan2(-direction[1], direction[0]) == pytest.approx(rec.gripper_yaw_rad, abs=1e-5)  # v points down
    (candidates,) = _rows(streams["world/candidates"], "Points3D:positions")
    np.testing.assert_allclose(candidates, rec.candidates_m, rtol=1e-6)  # in D_W's world metres
    (uv,) = _rows(streams["depth/patch/candidates"], "Points2D:positions")
    assert len(uv) == 2 and all(0 <= c <= 64 for p in uv for c in p)
    (cloud,) = _rows(streams["world/depth_patch"], "Points3D:positions")
    assert len(cloud) == np.isfinite(rec.depth_patch_m).sum()
    (text,) = _mono(streams["attributes"], "TextDocument:text")
    assert "gripper yaw (deg)" in text and SESSION_ID in text


def test_a_session_lays_its_iterations_one_after_another(tmp_path: Path) -> None:
    build_dataset(tmp_path / "data", n=3)
    out = tmp_path / "session.rrd"
    assert run(["--data", str(tmp_path / "data"), "show", SESSION_ID, "--rerun", str(out)]) == 0
    frames = _read(out)["gelsight/frame"]
    assert len(_rows(frames, "closure_time")) == 3 * 12
    assert sorted(set(_rows(frames, "iteration"))) == [0, 1, 2]
    session_s = _rows(frames, "session_time")
    assert session_s == sorted(session_s) and len(set(session_s)) == 36  # one axis, the iterations in turn
    jpeg = np.asarray(_mono(frames, "EncodedImage:blob")[0], np.uint8)
    assert cv2.imdecode(jpeg, cv2.IMREAD_COLOR).shape == (48, 64, 3)  # JPEG frames: a session stays small


def test_without_a_display_the_recording_goes_to_a_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    ids = build_dataset(tmp_path / "data", n=1)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("TMPDIR", str(tmp_path))
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    assert run(["--data", str(tmp_path / "data"), "show", str(ids[0]), "--rerun"]) == 0
    text = capsys.readouterr().out
    assert "no display for the rerun viewer here" in text
    written = list((tmp_path / "clothcli-rerun").glob("*.rrd"))
    assert len(written) == 1 and "gelsight/frame" in _read(written[0])


@pytest.mark.parametrize("args, words", [
    (["--rerun", "out.png"], ["a rerun recording is a .rrd file"]),
    (["out.rrd"], ["add --rerun"]),
    (["--rerun", "out.rrd", "--ref", "banana"], []),
])
def test_bad_rerun_arguments_are_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str],
                                          words: list[str]) -> None:
    ids = build_dataset(tmp_path, n=1)
    if "--ref" in args:
        args, ref, words = ["--rerun", str(tmp_path / "x.rrd")], "banana", ["not an iteration reference"]
    else:
        ref = str(ids[0])
    assert run(["--data", str(tmp_path), "show", ref, *args]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and all(w in err for w in words), err


def test_a_missing_viz_extra_is_one_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    ids = build_dataset(tmp_path, n=1)
    real_import = builtins.__import__

    def no_rerun(name: str, *args, **kwargs):
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError("No module named 'rerun'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rerun)
    assert run(["--data", str(tmp_path), "show", str(ids[0]), "--rerun", str(tmp_path / "x.rrd")]) != 0
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'clothcli[viz]'" in err
    assert not (tmp_path / "x.rrd").exists()
