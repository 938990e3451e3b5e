"""The RealSense driver's parts that run without a camera: rig fields, intrinsics → K, z16 → metres,
and (only where pyrealsense2 is importable) the "no camera connected" error from the real library."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from clothcli.errors import DeviceError, RigConfigError
from clothcli.rig.config import DeviceSpec
from clothcli.rig.realsense import RealSenseCamera, intrinsics_to_K
from clothcli.rig.registry import parse_device_config as parse_realsense_config
from clothcli.rig.replay import depth_counts_to_m

T = np.eye(4).tolist()


def test_intrinsics_become_a_camera_matrix():
    K = intrinsics_to_K(SimpleNamespace(fx=615.2, fy=614.8, ppx=322.1, ppy=241.7))
    assert K.tolist() == [[615.2, 0.0, 322.1], [0.0, 614.8, 241.7], [0.0, 0.0, 1.0]]


def test_z16_counts_scale_to_metres_with_nan_for_zero():
    depth_m = depth_counts_to_m(np.array([[0, 1000], [65535, 250]], np.uint16), 0.001)
    assert np.isnan(depth_m[0, 0]) and depth_m.dtype == np.float32
    assert depth_m[0, 1] == pytest.approx(1.0) and depth_m[1, 1] == pytest.approx(0.25)


def test_config_defaults_and_refusals():
    cfg = parse_realsense_config(DeviceSpec("depth", "realsense", {"T_cam_to_world": T, "serial": 1234}), "r.yaml")
    assert (cfg.serial, cfg.width, cfg.height, cfg.fps, cfg.rgb) == ("1234", 640, 480, 30, False)
    with pytest.raises(RigConfigError, match="devices.depth.T_cam_to_world: missing"):
        parse_realsense_config(DeviceSpec("depth", "realsense", {}), "r.yaml")
    with pytest.raises(RigConfigError, match="devices.depth.fps: expected an integer"):
        parse_realsense_config(DeviceSpec("depth", "realsense", {"T_cam_to_world": T, "fps": 29.5}), "r.yaml")


def test_no_camera_connected_is_a_clear_error():
    rs = pytest.importorskip("pyrealsense2", reason="the optional extra 'realsense' is not installed")
    camera = RealSenseCamera(parse_realsense_config(DeviceSpec("depth", "realsense", {"T_cam_to_world": T}),
                                                    "r.yaml"), rs)
    with pytest.raises(DeviceError, match="RealSense: no camera connected"):
        camera.connect()
