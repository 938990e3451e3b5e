"""The replay depth camera on recorded frames (16-bit PNG in mm, .npy in m) and their camera files."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
import yaml

from clothcli.errors import DeviceError, RigConfigError
from clothcli.rig.config import parse_rig
from clothcli.rig.registry import RigContext, build_device
from clothcli.rig.replay import read_camera_file, write_camera_file, write_depth_png

K = np.array([[365.0, 0.0, 32.0], [0.0, 365.0, 24.0], [0.0, 0.0, 1.0]])
T = np.array([[1, 0, 0, 0], [0, -1, 0, 0.1], [0, 0, -1, 1.0], [0, 0, 0, 1]], dtype=float)


def base_rig(depth: dict) -> dict:
    doc = yaml.safe_load(open(os.path.join(os.path.dirname(__file__), "..", "hardware", "sim.yaml")))
    doc["devices"]["depth"] = depth
    return doc


def build_depth(tmp_path, depth: dict):
    config = parse_rig(base_rig(depth), str(tmp_path / "rig.yaml"))
    return build_device(config.devices["depth"], RigContext(config=config))


def recording(tmp_path, n: int = 3) -> list[np.ndarray]:
    frames_dir = tmp_path / "frames"
    frames_dir.mkdir()
    rng = np.random.default_rng(0)
    depths = []
    for i in range(n):
        depth_m = (0.9 + 0.01 * i + rng.uniform(0, 0.05, (48, 64))).astype(np.float32)
        depth_m[0, :5] = np.nan  # no reading
        write_depth_png(frames_dir / f"depth_{i:04d}.png", depth_m)
        depths.append(depth_m)
    write_camera_file(frames_dir, K, T)
    return depths


def test_png_frames_in_millimetres_become_metres_with_nan(tmp_path):
    depths = recording(tmp_path)
    with build_depth(tmp_path, {"driver": "replay", "frames": "frames"}) as camera:
        frames = [camera.read() for _ in range(4)]
    for frame, want in zip(frames[:3], depths, strict=True):
        assert frame.depth_m.dtype == np.float32 and frame.depth_m.shape == (48, 64)
        assert np.isnan(frame.depth_m[0, :5]).all()
        assert np.nanmax(np.abs(frame.depth_m - want)) <= 0.0005 + 1e-6  # 1 mm counts
    assert np.array_equal(frames[3].depth_m, frames[0].depth_m, equal_nan=True)  # loops
    assert np.array_equal(frames[0].K, K) and np.array_equal(frames[0].T_cam_to_world, T)


def test_npy_frames_in_metres_and_inline_camera(tmp_path):
    folder = tmp_path / "npy"
    folder.mkdir()
    depth_m = np.full((10, 12), 1.25, np.float32)
    depth_m[2, 3], depth_m[4, 5] = 0.0, np.inf
    np.save(folder / "a.npy", depth_m)
    camera = build_depth(tmp_path, {"driver": "replay", "frames": "npy", "K": K.tolist(), "T_cam_to_world": T.tolist(),
                                    "loop": False})
    with camera:
        frame = camera.read()
        with pytest.raises(DeviceError, match="all 1 frames of .* replayed"):
            camera.read()
    assert np.isnan(frame.depth_m[2, 3]) and np.isnan(frame.depth_m[4, 5])
    assert np.nanmin(frame.depth_m) == pytest.approx(1.25)


def test_latest_mode_takes_the_newest_frame_and_refuses_a_stale_one(tmp_path):
    recording(tmp_path, 2)
    newest = tmp_path / "frames" / "depth_0000.png"  # older name, newest file
    os.utime(tmp_path / "frames" / "depth_0001.png", (time.time() - 100, time.time() - 100))
    os.utime(newest, None)
    camera = build_depth(tmp_path, {"driver": "replay", "frames": "frames", "latest": True, "max_age_s": 30})
    with camera:
        first = camera.read()
        os.utime(newest, (time.time() - 100, time.time() - 100))
        with pytest.raises(DeviceError, match="is 100.* s old .*is the recorder running"):
            camera.read()
    assert first.depth_m.shape == (48, 64)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ({"K": [[1, 0], [0, 1]], "T_cam_to_world": T.tolist()}, "K: expected a 3x3 matrix"),
        ({"K": K.tolist()}, "needs fields 'K'"),
        ({"K": K.tolist(), "T_cam_to_world": (T * 2).tolist()}, "T_cam_to_world: last row must be"),
        ({"K": K.tolist(), "T_cam_to_world": T.tolist(), "depth_unit_m": -1}, "depth_unit_m: expected a number > 0"),
    ],
)
def test_malformed_camera_files_are_refused(tmp_path, content, message):
    path = tmp_path / "camera.yaml"
    path.write_text(yaml.safe_dump(content))
    with pytest.raises(RigConfigError, match=message):
        read_camera_file(path)


@pytest.mark.parametrize(
    ("setup", "depth", "error", "message"),
    [
        ("none", {"driver": "replay", "frames": "nowhere"}, RigConfigError, "devices.depth.frames: no such folder"),
        ("empty", {"driver": "replay", "frames": "frames", "K": K.tolist(), "T_cam_to_world": T.tolist()},
         DeviceError, "holds no .png or .npy depth frames"),
        ("nocam", {"driver": "replay", "frames": "frames"}, RigConfigError, "no camera.yaml / camera.json beside"),
        ("both", {"driver": "replay", "frames": "frames", "K": K.tolist(), "T_cam_to_world": T.tolist()},
         RigConfigError, "keep one"),
        ("rgb", {"driver": "replay", "frames": "frames", "K": K.tolist(), "T_cam_to_world": T.tolist()},
         DeviceError, "expected a single-channel 16-bit PNG"),
    ],
)
def test_bad_recordings_are_clear_errors(tmp_path, setup, depth, error, message):
    import cv2

    if setup != "none":
        (tmp_path / "frames").mkdir()
    if setup == "both":
        write_camera_file(tmp_path / "frames", K, T)
    if setup in ("nocam", "rgb"):
        cv2.imwrite(str(tmp_path / "frames" / "x.png"), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(error, match=message):
        camera = build_depth(tmp_path, depth)
        camera.connect()
        camera.read()
