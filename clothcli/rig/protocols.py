"""The four device kinds a rig is made of, as small Protocols, and the values they exchange.

Every driver (simulated, real, replay) implements one of these; the collection procedure sees only
these, so it cannot tell a simulated device from a real one. Units are in the names.

World frame: x-y is the table plane, z up, table surface at z = 0, metres. The gripper always points
straight down; its only free rotation is the yaw about the vertical axis (radians, 0 = fingers close
along the world x axis).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class Pose:
    """A top-down gripper pose: TCP position in the world frame (m) and yaw about z (rad)."""

    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m, self.yaw_rad], dtype=np.float64)


@dataclass(frozen=True)
class ArmState:
    connected: bool
    mode: str  # "running", "idle", "protective_stop", "emergency_stop", "disconnected", ...
    protective_stop: bool = False
    detail: str = ""


@dataclass(frozen=True)
class GripperReading:
    """One sample of the gripper during a motion."""

    width_mm: float
    force_n: float
    moving: bool
    blocked: bool = False  # stopped on an object (force threshold reached)
    time_s: float = 0.0  # device clock, seconds


@dataclass(frozen=True)
class TactileFrame:
    image_rgb: np.ndarray  # uint8 (H, W, 3)
    time_s: float  # device clock, seconds


@dataclass(frozen=True)
class DepthFrame:
    depth_m: np.ndarray  # float32 (H, W), range along the optical axis; NaN where missing
    K: np.ndarray  # (3, 3) camera intrinsics, pixels
    T_cam_to_world: np.ndarray  # (4, 4) homogeneous, metres
    rgb: np.ndarray | None = None  # optional uint8 (H, W, 3)
    time_s: float = 0.0


@dataclass(frozen=True)
class DeviceInfo:
    """What `rig check` reports about a connected device."""

    kind: str
    driver: str
    model: str = ""
    version: str = ""
    details: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class GripperMotion:
    """The worst case of a motion the driver makes by itself (homing): widest opening, speed, force (None:
    the motion pushes on nothing the driver can set)."""

    width_mm: float
    speed_mm_s: float
    force_n: float | None = None


@runtime_checkable
class Device(Protocol):
    """What every device does. `connect` moves nothing (a gripper's homing is run by the safety gate after it)
    and, like `disconnect`, may be called again; any other call on a device that is not connected raises
    DeviceNotConnectedError (clothcli.errors), one line naming the device."""

    @property
    def is_connected(self) -> bool: ...
    def connect(self) -> None: ...
    def disconnect(self) -> None: ...
    def info(self) -> DeviceInfo: ...


@runtime_checkable
class Arm(Device, Protocol):
    def tcp_pose(self) -> Pose: ...
    def move_linear(self, target: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        """Blocking linear move of the TCP. Callers go through rig.safety.SafeArm, which checks limits."""
        ...

    def stop(self) -> None: ...
    def state(self) -> ArmState:
        """Never raises for a lost or closed connection: that is ArmState(connected=False, mode="disconnected")."""
        ...


@runtime_checkable
class Gripper(Device, Protocol):
    """A parallel gripper. A driver whose gripper must be homed (referenced, activated) before it moves sets
    `homing_pending` once connected; the safety gate then homes it (checking `homing_motion`)."""

    @property
    def homing_motion(self) -> GripperMotion:
        """What `home()` does at worst, for the safety gate (a driver that cannot say refuses homing)."""
        ...

    @property
    def move_force_n(self) -> float | None:
        """The force the fingers push with during a plain move or release (None: position control only)."""
        ...

    def home(self) -> None: ...
    def move_to(self, width_mm: float, speed_mm_s: float) -> None:
        """Blocking pre-position to an opening width."""
        ...

    def start_grasp(self, speed_mm_s: float, force_limit_n: float) -> None:
        """Start closing at constant speed; returns at once. Closure stops by itself at the force limit."""
        ...

    def read(self) -> GripperReading: ...
    def release(self, width_mm: float, speed_mm_s: float) -> None: ...
    def stop(self) -> None: ...


@runtime_checkable
class TactileSensor(Device, Protocol):
    sensor_id: str  # the elastomer in use (recorded with every iteration)
    fps: float  # frames per second the sensor delivers

    def read(self) -> TactileFrame:
        """The next frame; blocks until it is there (at most one frame period plus a timeout)."""
        ...


@runtime_checkable
class DepthCamera(Device, Protocol):
    def read(self) -> DepthFrame:
        """The next depth frame in metres (NaN where the camera has no reading), with the camera's K and pose."""
        ...
