"""The safety gate: every motion and force command is checked against the rig file before it is sent.

SafeArm and SafeGripper wrap any driver; a refused command raises SafetyError and reaches no device.
"""

from __future__ import annotations

import math

from clothcli.errors import SafetyError
from clothcli.rig.config import Limits, Workspace
from clothcli.rig.protocols import Arm, ArmState, DeviceInfo, Gripper, GripperReading, Pose


def check_arm_move(target: Pose, speed_m_s: float, accel_m_s2: float, workspace: Workspace, limits: Limits) -> None:
    values = (target.x_m, target.y_m, target.z_m, target.yaw_rad, speed_m_s, accel_m_s2)
    if not all(math.isfinite(v) for v in values):
        raise SafetyError(f"refused move: non-finite target or speed {values}")
    if not workspace.contains(target.x_m, target.y_m, target.z_m):
        raise SafetyError(
            f"refused move to ({target.x_m:.3f}, {target.y_m:.3f}, {target.z_m:.3f}) m: outside the workspace "
            f"x {workspace.x_m} y {workspace.y_m} z {workspace.z_m}"
        )
    if not 0 < speed_m_s <= limits.max_speed_m_s:
        raise SafetyError(f"refused move: speed {speed_m_s} m/s outside (0, {limits.max_speed_m_s}]")
    if not 0 < accel_m_s2 <= limits.max_accel_m_s2:
        raise SafetyError(f"refused move: acceleration {accel_m_s2} m/s² outside (0, {limits.max_accel_m_s2}]")


def check_gripper(width_mm: float | None, speed_mm_s: float, force_n: float | None, limits: Limits) -> None:
    if width_mm is not None and not (math.isfinite(width_mm) and 0 <= width_mm <= limits.max_width_mm):
        raise SafetyError(f"refused gripper command: width {width_mm} mm outside [0, {limits.max_width_mm}]")
    if not (math.isfinite(speed_mm_s) and 0 < speed_mm_s <= limits.max_gripper_speed_mm_s):
        raise SafetyError(
            f"refused gripper command: speed {speed_mm_s} mm/s outside (0, {limits.max_gripper_speed_mm_s}]"
        )
    if force_n is not None and not (math.isfinite(force_n) and 0 < force_n <= limits.max_grip_force_n):
        raise SafetyError(f"refused gripper command: force {force_n} N outside (0, {limits.max_grip_force_n}]")


class SafeArm:
    """An Arm that refuses any target outside the workspace or any speed over the limits."""

    def __init__(self, arm: Arm, workspace: Workspace, limits: Limits):
        self.inner, self.workspace, self.limits = arm, workspace, limits

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    def info(self) -> DeviceInfo:
        return self.inner.info()

    def tcp_pose(self) -> Pose:
        return self.inner.tcp_pose()

    def move_linear(self, target: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        check_arm_move(target, speed_m_s, accel_m_s2, self.workspace, self.limits)
        self.inner.move_linear(target, speed_m_s, accel_m_s2)

    def stop(self) -> None:
        self.inner.stop()

    def state(self) -> ArmState:
        return self.inner.state()


class SafeGripper:
    """A Gripper whose widths, speeds and force limits are checked against the rig's limits."""

    def __init__(self, gripper: Gripper, limits: Limits):
        self.inner, self.limits = gripper, limits

    def connect(self) -> None:
        self.inner.connect()

    def disconnect(self) -> None:
        self.inner.disconnect()

    def info(self) -> DeviceInfo:
        return self.inner.info()

    def home(self) -> None:
        self.inner.home()

    def move_to(self, width_mm: float, speed_mm_s: float) -> None:
        check_gripper(width_mm, speed_mm_s, None, self.limits)
        self.inner.move_to(width_mm, speed_mm_s)

    def start_grasp(self, speed_mm_s: float, force_limit_n: float) -> None:
        check_gripper(None, speed_mm_s, force_limit_n, self.limits)
        self.inner.start_grasp(speed_mm_s, force_limit_n)

    def read(self) -> GripperReading:
        return self.inner.read()

    def release(self, width_mm: float, speed_mm_s: float) -> None:
        check_gripper(width_mm, speed_mm_s, None, self.limits)
        self.inner.release(width_mm, speed_mm_s)

    def stop(self) -> None:
        self.inner.stop()
