"""The safety gate: every motion a rig can make is checked against the rig file before it is sent.

SafeArm and SafeGripper wrap any driver, and `build_device` hands out only these: the raw driver is a
private attribute, so nothing in clothcli can move a device around the gate. A refused command raises
SafetyError and reaches no device. What is checked:

- arm moves: target inside the workspace, speed and acceleration within the limits;
- gripper moves (`move_to`, `release`): width, speed, and the force the driver pushes with while it
  moves (its `move_force_n`: a Robotiq plain move, a WSG 50 pre-position, both configurable);
- grasps: speed and force limit;
- homing (`home`, and the homing a gripper that needs it gets right after connecting: a WSG 50 that is
  not referenced, a Robotiq that is not activated, where the driver's `home_on_connect` is on): the motion
  the driver says homing makes (`homing_motion`: how wide it opens, how fast, how hard); a driver that
  cannot say is refused.
"""

from __future__ import annotations

import math
from typing import Any

from clothcli.errors import SafetyError
from clothcli.rig.config import Limits, Workspace
from clothcli.rig.protocols import Arm, ArmState, DeviceInfo, Gripper, GripperMotion, GripperReading, Pose

__all__ = ["GripperMotion", "SafeArm", "SafeGripper", "check_arm_move", "check_gripper"]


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


def check_gripper(width_mm: float | None, speed_mm_s: float, force_n: float | None, limits: Limits,
                  what: str = "gripper command") -> None:
    if width_mm is not None and not (math.isfinite(width_mm) and 0 <= width_mm <= limits.max_width_mm):
        raise SafetyError(f"refused {what}: width {width_mm} mm outside [0, {limits.max_width_mm}]")
    if not (math.isfinite(speed_mm_s) and 0 < speed_mm_s <= limits.max_gripper_speed_mm_s):
        raise SafetyError(
            f"refused {what}: speed {speed_mm_s} mm/s outside (0, {limits.max_gripper_speed_mm_s}]"
        )
    if force_n is not None and not (math.isfinite(force_n) and 0 < force_n <= limits.max_grip_force_n):
        raise SafetyError(f"refused {what}: force {force_n} N outside (0, {limits.max_grip_force_n}]")


class _Gated:
    """What both gates share: the private driver, and the calls that move nothing."""

    def __init__(self, driver: Any):
        self._driver = driver

    def disconnect(self) -> None:
        self._driver.disconnect()

    @property
    def is_connected(self) -> bool:
        return bool(self._driver.is_connected)

    def info(self) -> DeviceInfo:
        return self._driver.info()

    def stop(self) -> None:
        self._driver.stop()

    def begin_iteration(self, iteration_index: int) -> None:
        """Simulated devices re-seed per iteration; real ones have no such hook."""
        hook = getattr(self._driver, "begin_iteration", None)
        if callable(hook):
            hook(iteration_index)

    @property
    def driver_name(self) -> str:
        return type(self._driver).__name__

    def __enter__(self) -> Any:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    def connect(self) -> None:
        self._driver.connect()


class SafeArm(_Gated):
    """An Arm that refuses any target outside the workspace or any speed over the limits."""

    def __init__(self, arm: Arm, workspace: Workspace, limits: Limits):
        super().__init__(arm)
        self.workspace, self.limits = workspace, limits

    def connect_readonly(self) -> None:
        """Listen without taking control where the driver can (ur_rtde); else a plain connect."""
        readonly = getattr(self._driver, "connect_readonly", None)
        (readonly if callable(readonly) else self._driver.connect)()

    @property
    def can_listen_only(self) -> bool:
        return callable(getattr(self._driver, "connect_readonly", None))

    def tcp_pose(self) -> Pose:
        return self._driver.tcp_pose()

    def move_linear(self, target: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        check_arm_move(target, speed_m_s, accel_m_s2, self.workspace, self.limits)
        self._driver.move_linear(target, speed_m_s, accel_m_s2)

    def state(self) -> ArmState:
        return self._driver.state()


class SafeGripper(_Gated):
    """A Gripper whose every motion (moves, grasps, homing) is checked against the rig's limits."""

    def __init__(self, gripper: Gripper, limits: Limits):
        super().__init__(gripper)
        self.limits = limits

    def connect(self, home: bool = True) -> None:
        """Connect (which moves nothing), then run the homing the driver says is due (an unreferenced WSG 50, a
        Robotiq not activated) through the gate; `home=False` (rig check) leaves it due."""
        self._driver.connect()
        if home and self.homing_pending:
            try:
                self.home()
            except BaseException:
                self._driver.disconnect()
                raise

    @property
    def homing_pending(self) -> bool:
        return bool(getattr(self._driver, "homing_pending", False))

    def home(self) -> None:
        motion = getattr(self._driver, "homing_motion", None)
        if not isinstance(motion, GripperMotion):
            raise SafetyError(f"refused homing: the {self.driver_name} driver does not say how its homing moves")
        check_gripper(motion.width_mm, motion.speed_mm_s, motion.force_n, self.limits, "homing")
        self._driver.home()

    def move_to(self, width_mm: float, speed_mm_s: float) -> None:
        check_gripper(width_mm, speed_mm_s, self._move_force_n(), self.limits)
        self._driver.move_to(width_mm, speed_mm_s)

    def start_grasp(self, speed_mm_s: float, force_limit_n: float) -> None:
        check_gripper(None, speed_mm_s, force_limit_n, self.limits)
        self._driver.start_grasp(speed_mm_s, force_limit_n)

    def read(self) -> GripperReading:
        return self._driver.read()

    def release(self, width_mm: float, speed_mm_s: float) -> None:
        check_gripper(width_mm, speed_mm_s, self._move_force_n(), self.limits)
        self._driver.release(width_mm, speed_mm_s)

    def _move_force_n(self) -> float | None:
        """The force the fingers may push with during a plain move (None: the driver sets no force)."""
        force = getattr(self._driver, "move_force_n", None)
        return None if force is None else float(force)
