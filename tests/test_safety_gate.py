"""The safety gate: nothing outside the rig file's limits reaches any driver, whatever is asked.

A property test: seeded random rigs (limits, the drivers' own move forces) and random commands (targets,
speeds, accelerations, widths, forces, homing, with NaN and infinities among them) through every gated
device that `build_device` hands out: the simulated arm and gripper, the UR arm (ur_rtde), the WSG 50
(connected to its loopback peer) and the Robotiq 2F-85. Between the gate and each driver sits a recorder
that notes every motion call that gets through (and does not forward it: the property is what reaches
the driver); the test's own oracle then checks each one against the limits.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from clothcli.errors import SafetyError
from clothcli.rig.config import parse_rig
from clothcli.rig.protocols import Pose
from clothcli.rig.registry import RigContext, build_device
from clothcli.rig.safety import GripperMotion, SafeArm, SafeGripper
from clothcli.testing.peers.finger import KinematicFinger
from clothcli.testing.peers.wsg50_peer import Wsg50Peer

MOTIONS = ("move_linear", "move_to", "release", "start_grasp", "home")
N_RIGS, N_COMMANDS = 6, 120


class Recorder:
    """Stands between the gate and a driver: motion calls are noted with what the driver would push with."""

    def __init__(self, driver):
        self.driver, self.calls = driver, []

    def __getattr__(self, name):
        if name in MOTIONS:
            def motion(*args):
                self.calls.append((name, args, getattr(self.driver, "move_force_n", None),
                                   getattr(self.driver, "homing_motion", None) if name == "home" else None))
            return motion
        return getattr(self.driver, name)


def random_rig(rng: np.random.Generator, gripper: dict, arm: dict) -> dict:
    return {
        "name": "gate", "workspace": {"x_m": sorted(rng.uniform(-0.5, 0.5, 2).tolist()),
                                      "y_m": sorted(rng.uniform(-0.5, 0.5, 2).tolist()),
                                      "z_m": [0.0, float(rng.uniform(0.1, 0.5))]},
        "limits": {"max_speed_m_s": float(rng.uniform(0.05, 0.5)), "max_accel_m_s2": float(rng.uniform(0.2, 2)),
                   "max_grip_force_n": float(rng.uniform(20, 100)),
                   "max_gripper_speed_mm_s": float(rng.uniform(20, 450)),
                   "max_width_mm": float(rng.uniform(40, 130))},
        "devices": {"arm": arm, "gripper": gripper, "tactile": {"driver": "sim"}, "depth": {"driver": "sim"}},
    }


def odd(rng: np.random.Generator, value: float) -> float:
    """Now and then NaN, an infinity or a negative instead of the value."""
    r = rng.random()
    return math.nan if r < 0.02 else math.inf if r < 0.04 else -abs(value) if r < 0.06 else value


def around(rng: np.random.Generator, low_high: tuple[float, float]) -> float:
    """Inside the range, or up to 30 % of its span beyond either end."""
    low, high = low_high
    span = high - low
    return odd(rng, float(rng.uniform(low - 0.3 * span, high + 0.3 * span)))


def drive(device, rng: np.random.Generator, limits) -> int:
    """Random commands through a gated device; returns how many the gate refused."""
    refused = 0
    for _ in range(N_COMMANDS):
        try:
            if isinstance(device, SafeArm):
                ws = device.workspace
                target = Pose(around(rng, ws.x_m), around(rng, ws.y_m), around(rng, ws.z_m),
                              odd(rng, rng.uniform(-4, 4)))
                device.move_linear(target, odd(rng, rng.uniform(0, 1.3 * limits.max_speed_m_s)),
                                   odd(rng, rng.uniform(0, 1.3 * limits.max_accel_m_s2)))
                continue
            kind = rng.choice(["move_to", "release", "start_grasp", "home"], p=[0.35, 0.25, 0.3, 0.1])
            width = odd(rng, rng.uniform(-5, 1.4 * limits.max_width_mm))
            speed = odd(rng, rng.uniform(0, 1.5 * limits.max_gripper_speed_mm_s))
            if kind == "start_grasp":
                device.start_grasp(speed, odd(rng, rng.uniform(0, 2.5 * limits.max_grip_force_n)))
            elif kind == "home":
                device.home()
            else:
                getattr(device, kind)(width, speed)
        except SafetyError:
            refused += 1
    return refused


def within(value, low, high) -> bool:
    return value is not None and math.isfinite(value) and low <= value <= high


def assert_only_safe_calls_got_through(calls, config) -> None:
    ws, lim = config.workspace, config.limits
    for name, args, move_force_n, homing in calls:
        if name == "move_linear":
            target, speed, accel = args
            assert ws.contains(target.x_m, target.y_m, target.z_m) and math.isfinite(target.yaw_rad), args
            assert 0 < speed <= lim.max_speed_m_s and 0 < accel <= lim.max_accel_m_s2, args
        elif name in ("move_to", "release"):
            width, speed = args
            assert within(width, 0, lim.max_width_mm) and 0 < speed <= lim.max_gripper_speed_mm_s, args
            assert move_force_n is None or 0 < move_force_n <= lim.max_grip_force_n, (name, move_force_n)
        elif name == "start_grasp":
            speed, force = args
            assert 0 < speed <= lim.max_gripper_speed_mm_s and within(force, 1e-12, lim.max_grip_force_n), args
        else:
            assert isinstance(homing, GripperMotion), homing
            assert within(homing.width_mm, 0, lim.max_width_mm), homing
            assert 0 < homing.speed_mm_s <= lim.max_gripper_speed_mm_s, homing
            assert homing.force_n is None or 0 < homing.force_n <= lim.max_grip_force_n, homing


def _gated(config, kind: str, connect_first: bool = False):
    device = build_device(config.devices[kind], RigContext(config))
    assert isinstance(device, SafeArm if kind == "arm" else SafeGripper)
    assert not hasattr(device, "inner")  # the raw driver is private
    if connect_first:
        device.connect()
    recorder = Recorder(device._driver)
    device._driver = recorder
    return device, recorder


@pytest.mark.parametrize("driver", ["sim", "ur_rtde", "wsg50", "robotiq"])
def test_no_command_outside_the_limits_reaches_any_driver(driver):
    rng = np.random.default_rng(["sim", "ur_rtde", "wsg50", "robotiq"].index(driver) + 2018)
    total_calls = total_refused = 0
    kinds_through: set[str] = set()
    for _ in range(N_RIGS):
        peer = None
        arm, gripper = {"driver": "sim"}, {"driver": "sim"}
        if driver == "ur_rtde":
            arm = {"driver": "ur_rtde", "host": "127.0.0.90"}  # built, never connected: the recorder answers
        elif driver == "wsg50":
            peer = Wsg50Peer("127.0.0.91", 0, finger=KinematicFinger(width_mm=110.0, object_width_mm=None)).start()
            gripper = {"driver": "wsg50", "host": "127.0.0.91", "port": peer.port,
                       "move_force_n": float(rng.uniform(5, 80))}
        elif driver == "robotiq":
            gripper = {"driver": "robotiq", "transport": "tcp", "host": "127.0.0.92",
                       "move_force_n": float(rng.uniform(20, 235))}
        config = parse_rig(random_rig(rng, gripper, arm))
        try:
            for kind in ("arm",) if driver == "ur_rtde" else ("arm", "gripper") if driver == "sim" else ("gripper",):
                device, recorder = _gated(config, kind, connect_first=driver == "wsg50")
                total_refused += drive(device, rng, config.limits)
                assert_only_safe_calls_got_through(recorder.calls, config)
                total_calls += len(recorder.calls)
                kinds_through |= {c[0] for c in recorder.calls}
                if driver == "wsg50":
                    device._driver = recorder.driver
                    device.disconnect()
        finally:
            if peer is not None:
                peer.stop()
    # the property is not vacuous: commands of every kind got through, and many were refused
    assert total_calls > 50 and total_refused > 50
    expected = {"move_linear"} if driver == "ur_rtde" else {"move_to", "release", "start_grasp"}
    assert expected <= kinds_through


def test_a_robotiq_move_force_over_the_rig_limit_is_refused():
    """The 2F-85 pushes plain moves with move_force_n (up to 235 N): over max_grip_force_n it never moves."""
    doc = random_rig(np.random.default_rng(1), {"driver": "robotiq", "transport": "tcp", "host": "127.0.0.92",
                                                "move_force_n": 120.0}, {"driver": "sim"})
    doc["limits"].update(max_grip_force_n=40.0, max_width_mm=85.0, max_gripper_speed_mm_s=150.0)
    device, recorder = _gated(parse_rig(doc), "gripper")
    for move in (device.move_to, device.release):
        with pytest.raises(SafetyError, match="force 120.0 N outside"):
            move(50.0, 100.0)
    assert recorder.calls == []


def test_homing_is_checked_too():
    doc = random_rig(np.random.default_rng(2), {"driver": "robotiq", "transport": "tcp", "host": "127.0.0.92"},
                     {"driver": "sim"})
    doc["limits"].update(max_width_mm=60.0, max_gripper_speed_mm_s=150.0)
    device, recorder = _gated(parse_rig(doc), "gripper")
    with pytest.raises(SafetyError, match="refused homing: width 85.0 mm outside"):
        device.home()  # activation opens the 2F-85 to its full 85 mm
    doc["limits"].update(max_width_mm=85.0, max_gripper_speed_mm_s=100.0)
    device, recorder = _gated(parse_rig(doc), "gripper")
    with pytest.raises(SafetyError, match="refused homing: speed 150.0 mm/s"):
        device.home()
    assert recorder.calls == []
