"""Every driver says whether it is connected, and a call on one that is not raises one clear error
(DeviceNotConnectedError, a DeviceError naming the device) before anything reaches the wire."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from clothcli.errors import DeviceError, DeviceNotConnectedError
from clothcli.rig.config import DEFAULT_RIG_PATH, Limits, Workspace, parse_rig
from clothcli.rig.opencv_gelsight import GelSightConfig, OpenCVGelSight
from clothcli.rig.protocols import Arm, DepthCamera, Device, Gripper, Pose, TactileSensor
from clothcli.rig.realsense import RealSenseCamera, RealSenseConfig
from clothcli.rig.registry import build_rig
from clothcli.rig.replay import CameraModel, ReplayConfig, ReplayDepthCamera
from clothcli.rig.robotiq import Robotiq2F85Gripper
from clothcli.rig.ur_rtde import URArm, URConfig
from clothcli.rig.wsg50 import Wsg50Gripper
from clothcli.testing.peers.wsg50_peer import Wsg50Peer

WORKSPACE = Workspace((-0.4, 0.4), (-0.35, 0.35), (0.0, 0.4))
LIMITS = Limits(0.25, 1.0, 40.0, 420.0, 110.0)


def real_drivers(tmp_path):
    """Each real driver, built but not connected (no device, no peer needed for that)."""
    return [
        ("wsg50", Wsg50Gripper("127.0.0.9"), lambda d: d.read()),
        ("robotiq", Robotiq2F85Gripper(lambda: None, "2F-85 on nothing"), lambda d: d.read()),
        ("ur_rtde", URArm(URConfig(host="127.0.0.9"), WORKSPACE, LIMITS), lambda d: d.tcp_pose()),
        ("ur_rtde move", URArm(URConfig(host="127.0.0.9"), WORKSPACE, LIMITS),
         lambda d: d.move_linear(Pose(0.0, 0.0, 0.2), 0.1, 0.5)),
        ("opencv", OpenCVGelSight(GelSightConfig(source=str(tmp_path))), lambda d: d.read()),
        ("realsense", RealSenseCamera(RealSenseConfig(T_cam_to_world=np.eye(4)), rs_module=None), lambda d: d.read()),
        ("replay", ReplayDepthCamera(ReplayConfig(frames=tmp_path), CameraModel(np.eye(3), np.eye(4))),
         lambda d: d.read()),
    ]


def test_every_real_driver_refuses_a_call_before_connect(tmp_path):
    for name, device, call in real_drivers(tmp_path):
        assert isinstance(device, Device) and device.is_connected is False, name
        with pytest.raises(DeviceNotConnectedError, match="not connected"):
            call(device)
        device.disconnect()  # disconnecting what never connected is fine
    arm = URArm(URConfig(host="127.0.0.9"), WORKSPACE, LIMITS)
    assert arm.state().mode == "disconnected"  # a state query answers instead of raising


def test_the_simulated_devices_say_it_too():
    rig = build_rig(parse_rig(yaml.safe_load(DEFAULT_RIG_PATH.read_text())), seed=0, garment_id=1)
    assert isinstance(rig.arm._driver, Arm) and isinstance(rig.gripper._driver, Gripper)
    assert isinstance(rig.tactile, TactileSensor) and isinstance(rig.depth, DepthCamera)
    assert not any(d.is_connected for d in rig.devices().values())
    for call in (rig.arm.tcp_pose, rig.gripper.read, rig.tactile.read, rig.depth.read):
        with pytest.raises(DeviceNotConnectedError, match=r"sim \w+: not connected"):
            call()
    with rig:
        assert all(d.is_connected for d in rig.devices().values())
        rig.depth.read()
    assert not any(d.is_connected for d in rig.devices().values())


def test_a_dropped_link_leaves_the_driver_not_connected_and_says_so():
    peer = Wsg50Peer("127.0.0.9", 0).start()
    gripper = Wsg50Gripper("127.0.0.9", peer.port, reply_timeout_s=0.3)
    gripper.connect()
    assert gripper.is_connected
    peer.stop()
    with pytest.raises(DeviceError):
        gripper.read()
    assert not gripper.is_connected
    with pytest.raises(DeviceNotConnectedError, match="WSG 50 at 127.0.0.9:.*not connected"):
        gripper.read()
