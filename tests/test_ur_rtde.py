"""The UR driver's pure parts: the top-down Pose ↔ UR pose vector conversion and the rig-file fields."""

from __future__ import annotations

import math

import numpy as np
import pytest

from clothcli.errors import RigConfigError
from clothcli.rig.config import DeviceSpec
from clothcli.rig.protocols import Pose
from clothcli.rig.registry import parse_device_config as parse_ur_config
from clothcli.rig.ur_rtde import (
    BaseInWorld,
    rotation_from_rotvec,
    tool_tilt_rad,
    topdown_to_ur_pose,
    ur_pose_to_topdown,
)


def test_yaw_zero_is_the_classic_top_down_rotation_vector():
    vector = topdown_to_ur_pose(Pose(0.1, -0.4, 0.3, 0.0), BaseInWorld())
    assert vector == pytest.approx([0.1, -0.4, 0.3, math.pi, 0.0, 0.0])


@pytest.mark.parametrize("yaw_rad", [0.0, 0.4, math.pi / 2, -1.2, 3.0, -3.1])
def test_rotation_points_the_tool_down_with_its_x_axis_at_the_yaw(yaw_rad):
    R = rotation_from_rotvec(np.array(topdown_to_ur_pose(Pose(0, 0, 0.2, yaw_rad), BaseInWorld())[3:]))
    assert R[:, 2] == pytest.approx([0.0, 0.0, -1.0], abs=1e-12)  # tool z straight down
    assert R[:, 0] == pytest.approx([math.cos(yaw_rad), math.sin(yaw_rad), 0.0], abs=1e-12)  # closing axis
    assert np.linalg.det(R) == pytest.approx(1.0)


@pytest.mark.parametrize("base", [BaseInWorld(), BaseInWorld(0.3, -0.5, 0.02, 0.0), BaseInWorld(-0.2, 0.6, 0.0, 2.5)])
@pytest.mark.parametrize("pose", [Pose(0.0, 0.0, 0.15, 0.0), Pose(0.12, -0.08, 0.05, 1.1), Pose(-0.3, 0.2, 0.3, -2.9)])
def test_round_trip_through_the_base_frame(base, pose):
    back = ur_pose_to_topdown(topdown_to_ur_pose(pose, base), base)
    assert back.as_array() == pytest.approx(pose.as_array(), abs=1e-9)


def test_base_yaw_rotates_positions_into_the_base_frame():
    # base turned 90° about z: world +x is base -y
    vector = topdown_to_ur_pose(Pose(0.5, 0.0, 0.1, math.pi / 2), BaseInWorld(yaw_rad=math.pi / 2))
    assert vector[:3] == pytest.approx([0.0, -0.5, 0.1], abs=1e-12)
    assert vector[3:] == pytest.approx([math.pi, 0.0, 0.0], abs=1e-12)  # yaw 0 in the base frame


def test_tilt_of_a_non_top_down_pose():
    assert tool_tilt_rad([0, 0, 0, math.pi, 0, 0]) == pytest.approx(0.0, abs=1e-9)
    assert math.degrees(tool_tilt_rad([0, 0, 0, 0, 0, 0])) == pytest.approx(180.0)  # flange pointing up
    tilted = rotation_from_rotvec(np.array([math.pi, 0, 0])) @ rotation_from_rotvec(np.array([0, 0.2, 0]))
    assert math.degrees(math.acos(-tilted[2, 2])) == pytest.approx(math.degrees(0.2))


def spec(**params) -> DeviceSpec:
    return DeviceSpec("arm", "ur_rtde", params)


def test_config_fields_and_defaults():
    cfg = parse_ur_config(spec(host="10.0.0.2", frequency_hz=125, base_in_world={"x_m": 0.4, "yaw_rad": 1.0},
                               tcp_offset=[0, 0, 0.2, 0, 0, 0]), "rig.yaml")
    assert (cfg.host, cfg.frequency_hz, cfg.timeout_s) == ("10.0.0.2", 125.0, 3.0)
    assert cfg.base == BaseInWorld(0.4, 0.0, 0.0, 1.0)
    assert cfg.tcp_offset == (0, 0, 0.2, 0, 0, 0)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({}, "devices.arm.host: missing"),
        ({"host": "h", "speed": 1}, "devices.arm.speed: not a field of driver 'ur_rtde'"),
        ({"host": "h", "timeout_s": 0}, "devices.arm.timeout_s: must be > 0"),
        ({"host": "h", "tcp_offset": [0, 0, 0.2]}, "devices.arm.tcp_offset: expected a 1x6 matrix"),
        ({"host": "h", "base_in_world": {"x": 1}}, "devices.arm.base_in_world: 'x' is not a field"),
        ({"host": "h", "base_in_world": {"yaw_rad": "east"}}, "devices.arm.base_in_world.yaw_rad: expected a number"),
    ],
)
def test_malformed_fields_are_refused_with_field_and_reason(params, message):
    with pytest.raises(RigConfigError, match=message.replace("(", r"\(")):
        parse_ur_config(spec(**params), "rig.yaml")
