"""`rig check` as a library: open each device of a rig file in turn and say what it found.

Every device is built, connected, read and released on its own, so one that fails (a missing extra, a
stopped peer, a camera that yields nothing) is one failed report and the others still report. Nothing
moves unless `move=True`, and then only a small move through the same safety gate the collection uses.
Without `move`, the arm is opened receive-only where the driver can (ur_rtde: no control interface, no
URScript upload), so checking a rig can never take control of the robot, and a gripper that needs homing
(activation) is left as it is and the report says so: `collect` homes it when it connects.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from clothcli.errors import ClothError
from clothcli.rig.config import DEVICE_KINDS, RigConfig
from clothcli.rig.protocols import DepthCamera, Pose, TactileSensor
from clothcli.rig.registry import RigContext, build_device
from clothcli.rig.safety import SafeArm, SafeGripper

ARM_TEST_MOVE_M = 0.01  # the --move check lifts (or lowers) the TCP this far and comes back
ARM_TEST_SPEED_M_S = 0.02
GRIPPER_TEST_MOVE_MM = 5.0
GRIPPER_TEST_SPEED_MM_S = 10.0


@dataclass
class DeviceReport:
    kind: str
    driver: str
    ok: bool = False
    model: str = ""
    version: str = ""
    found: list[str] = field(default_factory=list)  # what it reported: state, frame size and rate, ...
    error: str = ""

    @property
    def summary(self) -> str:
        return "; ".join(self.found)


def check_rig(config: RigConfig, move: bool = False, n_frames: int = 5,
              on_report: Callable[[DeviceReport], None] | None = None) -> list[DeviceReport]:
    """Check every device of the rig; returns one report per device kind, in the rig file's order."""
    context = RigContext(config=config)
    reports = []
    for kind in DEVICE_KINDS:
        spec = config.devices[kind]
        report = DeviceReport(kind=kind, driver=spec.driver)
        device = None
        try:
            device = build_device(spec, context)  # arm and gripper come behind the safety gate
            CHECKS[kind](device, report, move, n_frames)
            info = device.info()
            report.model, report.version = info.model, info.version
            report.ok = True
        except ClothError as exc:
            report.error = str(exc)
        except Exception as exc:  # noqa: BLE001 - a driver bug must not hide the other devices
            report.error = f"unexpected {type(exc).__name__}: {exc}"
        finally:
            if device is not None:
                _release(device, report)
        reports.append(report)
        if on_report is not None:
            on_report(report)
    return reports


def _release(device: Any, report: DeviceReport) -> None:
    try:
        device.disconnect()
    except Exception as exc:  # noqa: BLE001 - report it, keep going
        if report.ok:
            report.ok, report.error = False, f"did not disconnect cleanly: {exc}"


def _check_arm(arm: SafeArm, report: DeviceReport, move: bool, n_frames: int) -> None:
    if not move and arm.can_listen_only:
        arm.connect_readonly()
        report.found.append("receive-only (no control)")
    else:
        arm.connect()
    state = arm.state()
    report.found.append(f"state {state.mode}" + (f" ({state.detail})" if state.detail else ""))
    if state.protective_stop or state.mode in ("emergency_stop", "safeguard_stop", "fault", "disconnected"):
        raise _DeviceNotReady(f"arm in {state.mode}: clear it on the pendant, then check again")
    pose = arm.tcp_pose()
    report.found.append(f"TCP ({pose.x_m:.3f}, {pose.y_m:.3f}, {pose.z_m:.3f}) m, "
                        f"yaw {math.degrees(pose.yaw_rad):.1f}°")
    if move:
        up = Pose(pose.x_m, pose.y_m, pose.z_m + ARM_TEST_MOVE_M, pose.yaw_rad)
        if not arm.workspace.contains(up.x_m, up.y_m, up.z_m):
            up = Pose(pose.x_m, pose.y_m, pose.z_m - ARM_TEST_MOVE_M, pose.yaw_rad)
        speed = min(ARM_TEST_SPEED_M_S, arm.limits.max_speed_m_s)
        accel = min(0.1, arm.limits.max_accel_m_s2)
        arm.move_linear(up, speed, accel)
        arm.move_linear(pose, speed, accel)
        report.found.append(f"moved {ARM_TEST_MOVE_M * 1000:.0f} mm and back")


def _check_gripper(gripper: SafeGripper, report: DeviceReport, move: bool, n_frames: int) -> None:
    gripper.connect(home=move)
    reading = gripper.read()
    report.found.append(f"width {reading.width_mm:.1f} mm, force {reading.force_n:.1f} N"
                        + (", moving" if reading.moving else ""))
    if gripper.homing_pending:
        report.found.append("not homed / not activated: collect homes it on connect (the fingers move)")
    if move:
        width = reading.width_mm
        target = width + GRIPPER_TEST_MOVE_MM if width + GRIPPER_TEST_MOVE_MM <= gripper.limits.max_width_mm \
            else width - GRIPPER_TEST_MOVE_MM
        speed = min(GRIPPER_TEST_SPEED_MM_S, gripper.limits.max_gripper_speed_mm_s)
        gripper.move_to(target, speed)
        gripper.move_to(width, speed)
        report.found.append(f"moved to {target:.1f} mm and back")


def _frame_rate_hz(times_s: list[float]) -> float | None:
    span = times_s[-1] - times_s[0] if len(times_s) > 1 else 0.0
    return (len(times_s) - 1) / span if span > 0 else None


def _check_tactile(sensor: TactileSensor, report: DeviceReport, move: bool, n_frames: int) -> None:
    sensor.connect()
    frames = [sensor.read() for _ in range(max(2, n_frames))]
    height, width = frames[0].image_rgb.shape[:2]
    rate = _frame_rate_hz([f.time_s for f in frames])
    report.found.append(f"sensor {sensor.sensor_id}: {width}x{height} RGB frames")
    report.found.append(f"{rate:.1f} fps measured over {len(frames)} frames (rig file: {sensor.fps:g})"
                        if rate else f"{len(frames)} frames")


def _check_depth(camera: DepthCamera, report: DeviceReport, move: bool, n_frames: int) -> None:
    camera.connect()
    frames = [camera.read() for _ in range(max(2, min(n_frames, 3)))]
    depth_m = frames[-1].depth_m
    valid = np.isfinite(depth_m)
    report.found.append(f"{depth_m.shape[1]}x{depth_m.shape[0]} depth, {valid.mean() * 100:.0f}% valid"
                        + (f", {np.nanmin(depth_m):.2f}-{np.nanmax(depth_m):.2f} m" if valid.any() else ""))
    K = frames[-1].K
    report.found.append(f"fx {K[0, 0]:.1f} fy {K[1, 1]:.1f} px" + (", with RGB" if frames[-1].rgb is not None else ""))
    rate = _frame_rate_hz([f.time_s for f in frames])
    if rate and getattr(camera, "live", True):
        report.found.append(f"{rate:.1f} frames/s")


class _DeviceNotReady(ClothError):
    """Connected, but in a state the collection cannot start from."""


CHECKS: dict[str, Callable[[Any, DeviceReport, bool, int], None]] = {
    "arm": _check_arm, "gripper": _check_gripper, "tactile": _check_tactile, "depth": _check_depth,
}
