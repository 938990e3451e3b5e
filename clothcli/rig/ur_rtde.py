"""A Universal Robots arm (the paper's UR5) through the `ur-rtde` library (optional extra: pip install 'clothcli[ur]').

Receive side: RTDEReceiveInterface streams TCP pose, robot mode, safety mode and safety bits.
Control side: RTDEControlInterface.moveL (blocking linear move with speed and acceleration), stopL.

Tool orientation convention. The gripper always points straight down, so a clothcli Pose is (x, y, z, yaw).
The controller's TCP (set on the pendant, or by `tcp_offset` here) must have its z axis along the fingers,
pointing away from the flange, and its x axis along the fingers' closing direction. Then yaw ψ = 0 means
tool x = world x and tool z = -world z, i.e. R = Rz(ψ)·Rx(π), whose UR rotation vector is
`π·(cos ψ/2, sin ψ/2, 0)` (a half turn about a horizontal axis at ψ/2; ψ = 0 gives the familiar [π, 0, 0]).
The robot base may sit anywhere on the table with its z axis vertical: `base_in_world` gives its position
(m) and its yaw (rad) in the world frame, and poses are converted both ways.

Never hanging. ur_rtde's constructors hold Python's GIL while they wait on the socket and have no timeout
against a controller that accepts the connection and then says nothing (found by experiment with 1.6.5), so
before handing over to ur_rtde this driver runs the whole RTDE handshake itself with socket timeouts
(version, controller version, output recipe, start, first data package, pause). A controller that goes
silent later is caught by the TCP pose's timestamp not advancing within `timeout_s`; a dropped connection
by isConnected().

Tested here against a loopback RTDE peer (clothcli/rig/loopback/rtde_peer.py) with the real ur_rtde
library: the receive side, the handshake, a silent peer, a dropped connection, a protective stop, the
pose conversion and every refusal. NOT tested without a controller: the control interface beyond its
connection errors — its dashboard exchange (port 29999), the URScript upload (port 30002) and the script's
RTDE input registers, moveL and stopL actually moving, setTcp, and a protective stop raised during motion.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from clothcli.errors import DeviceError, RigConfigError
from clothcli.rig import rtde_wire as wire
from clothcli.rig.config import DeviceSpec, Limits, Workspace
from clothcli.rig.params import DeviceParams
from clothcli.rig.protocols import ArmState, DeviceInfo, Pose
from clothcli.rig.registry import RigContext, register
from clothcli.rig.safety import check_arm_move

RECEIVE_VARIABLES = ["timestamp", "actual_TCP_pose", "robot_mode", "safety_mode", "safety_status_bits",
                     "runtime_state"]
ROBOT_MODES = {-1: "no_controller", 0: "disconnected", 1: "confirm_safety", 2: "booting", 3: "power_off",
               4: "power_on", 5: "idle", 6: "backdrive", 7: "running", 8: "updating_firmware"}
SAFETY_MODES = {1: "normal", 2: "reduced", 3: "protective_stop", 4: "recovery", 5: "safeguard_stop",
                6: "system_emergency_stop", 7: "robot_emergency_stop", 8: "violation", 9: "fault",
                10: "validate_joint_id", 11: "undefined", 12: "automatic_mode_safeguard_stop",
                13: "system_three_position_enabling_stop"}
BIT_PROTECTIVE_STOPPED, BIT_EMERGENCY_STOPPED = 1 << 2, 1 << 7
BIT_SAFEGUARD_STOPPED, BIT_VIOLATION, BIT_FAULT = 1 << 4, 1 << 8, 1 << 9
CONTROL_NEEDS = ("the control interface needs the dashboard server (port 29999), remote control mode on an "
                 "e-Series, and uploads a URScript program (port 30002)")


# --- pose conversion (pure) --------------------------------------------------------------------------------
@dataclass(frozen=True)
class BaseInWorld:
    """Where the robot base sits in the world frame: position (m) and yaw about the vertical (rad)."""

    x_m: float = 0.0
    y_m: float = 0.0
    z_m: float = 0.0
    yaw_rad: float = 0.0


def _wrap_angle(angle_rad: float) -> float:
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))


def topdown_to_ur_pose(pose: Pose, base: BaseInWorld) -> list[float]:
    """World-frame top-down Pose → UR pose vector [x, y, z, rx, ry, rz] in the base frame (m, axis-angle rad)."""
    c, s = math.cos(base.yaw_rad), math.sin(base.yaw_rad)
    dx, dy = pose.x_m - base.x_m, pose.y_m - base.y_m
    yaw_base = _wrap_angle(pose.yaw_rad - base.yaw_rad)
    half = yaw_base / 2.0
    return [c * dx + s * dy, -s * dx + c * dy, pose.z_m - base.z_m,
            math.pi * math.cos(half), math.pi * math.sin(half), 0.0]


def rotation_from_rotvec(rotvec: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    kx, ky, kz = np.asarray(rotvec, dtype=np.float64) / angle
    K = np.array([[0.0, -kz, ky], [kz, 0.0, -kx], [-ky, kx, 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def tool_tilt_rad(ur_pose: list[float]) -> float:
    """Angle between the tool's z axis and straight down (0 for a top-down pose)."""
    R = rotation_from_rotvec(np.asarray(ur_pose[3:6]))
    return math.acos(max(-1.0, min(1.0, -R[2, 2])))


def ur_pose_to_topdown(ur_pose: list[float], base: BaseInWorld) -> Pose:
    """UR pose vector (base frame) → world-frame Pose; the yaw is the tool x axis' heading."""
    R = rotation_from_rotvec(np.asarray(ur_pose[3:6]))
    yaw_base = math.atan2(R[1, 0], R[0, 0])
    c, s = math.cos(base.yaw_rad), math.sin(base.yaw_rad)
    x, y, z = ur_pose[:3]
    return Pose(base.x_m + c * x - s * y, base.y_m + s * x + c * y, base.z_m + z,
                _wrap_angle(yaw_base + base.yaw_rad))


# --- pre-flight handshake ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ControllerHello:
    version: tuple[int, int, int, int]
    frequency_hz: float
    first_values: dict[str, Any]


def rtde_preflight(host: str, port: int, timeout_s: float, frequency_hz: float | None,
                   variables: list[str]) -> ControllerHello:
    """The full RTDE receive handshake with socket timeouts; proves the controller answers before ur_rtde runs."""
    where = f"UR controller {host}:{port}"
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except OSError as exc:
        raise DeviceError(f"{where}: cannot connect to RTDE ({exc.strerror or exc}); is the arm on and the IP "
                          f"right?") from None
    try:
        sock.settimeout(timeout_s)
        step = "protocol version"
        sock.sendall(wire.encode(wire.REQUEST_PROTOCOL_VERSION, struct.pack(">H", wire.PROTOCOL_VERSION)))
        if not _reply(sock, wire.REQUEST_PROTOCOL_VERSION)[0]:
            raise DeviceError(f"{where}: controller refused RTDE protocol version 2 (needs CB3 3.5+ or e-Series)")
        step = "controller version"
        sock.sendall(wire.encode(wire.GET_URCONTROL_VERSION))
        version = struct.unpack(">IIII", _reply(sock, wire.GET_URCONTROL_VERSION)[:16])
        rate_hz = frequency_hz if frequency_hz is not None else (500.0 if version[0] > 3 else 125.0)
        step = "output recipe"
        sock.sendall(wire.encode_setup_outputs(rate_hz, variables))
        recipe = _reply(sock, wire.CONTROL_PACKAGE_SETUP_OUTPUTS)
        types = recipe[1:].decode().split(",")
        if len(types) != len(variables):
            raise ValueError(f"recipe reply lists {len(types)} types for {len(variables)} variables")
        missing = [name for name, kind in zip(variables, types, strict=True) if kind not in wire.TYPE_FORMATS]
        if recipe[0] == 0 or missing:
            raise DeviceError(f"{where}: controller {_version_text(version)} does not offer RTDE outputs "
                              f"{', '.join(missing) or variables} at {rate_hz:g} Hz")
        step = "start"
        sock.sendall(wire.encode(wire.CONTROL_PACKAGE_START))
        if not _reply(sock, wire.CONTROL_PACKAGE_START)[0]:
            raise DeviceError(f"{where}: controller refused to start RTDE streaming")
        step = "first data package"
        data = _reply(sock, wire.DATA_PACKAGE)
        values = dict(zip(variables, wire.decode_values(types, data[1:]), strict=True))
        step = "pause"
        sock.sendall(wire.encode(wire.CONTROL_PACKAGE_PAUSE))
        _reply(sock, wire.CONTROL_PACKAGE_PAUSE)
        return ControllerHello(version, rate_hz, values)
    except TimeoutError:
        raise DeviceError(f"{where}: no answer to the RTDE {step} request within {timeout_s:g} s") from None
    except (ConnectionError, OSError, ValueError, struct.error) as exc:
        raise DeviceError(f"{where}: RTDE {step} failed ({exc})") from None
    finally:
        sock.close()


def _reply(sock: socket.socket, expected: str) -> bytes:
    """The payload of the next packet of this type; text messages and stray data packages are skipped."""
    while True:
        packet_type, payload = wire.read_packet(sock)
        if packet_type == expected:
            if not payload:
                raise ValueError(f"empty '{expected}' reply")
            return payload
        if packet_type not in (wire.TEXT_MESSAGE, wire.DATA_PACKAGE):
            raise ValueError(f"expected an '{expected}' packet, got '{packet_type}'")


def _version_text(version: tuple[int, ...]) -> str:
    return ".".join(str(v) for v in version)


# --- the driver --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class URConfig:
    host: str  # RTDE's port 30004 is fixed in ur_rtde, so only the address is configurable
    frequency_hz: float | None = None  # None: ur_rtde's default (500 Hz e-Series, 125 Hz CB3)
    timeout_s: float = 3.0
    base: BaseInWorld = BaseInWorld()
    tcp_offset: tuple[float, ...] | None = None  # [x, y, z, rx, ry, rz] m / rad, flange → fingertip centre
    max_tilt_deg: float = 5.0
    stop_decel_m_s2: float = 2.0


class URArm:
    """One UR arm; connect() takes control (receive + control), connect_readonly() only listens."""

    def __init__(self, config: URConfig, workspace: Workspace, limits: Limits):
        import rtde_control
        import rtde_receive

        self._rtde_receive, self._rtde_control = rtde_receive, rtde_control
        self.config, self.workspace, self.limits = config, workspace, limits
        self._receive: Any = None
        self._control: Any = None
        self._hello: ControllerHello | None = None
        self._last_timestamp = -1.0
        self._last_fresh = 0.0

    # connection -------------------------------------------------------------------------------------------
    def connect_readonly(self) -> None:
        """Receive interface only: reads pose and state, can never move the arm (what `rig check` uses)."""
        if self._receive is not None:
            return
        cfg = self.config
        self._hello = rtde_preflight(cfg.host, wire.RTDE_PORT, cfg.timeout_s, cfg.frequency_hz, RECEIVE_VARIABLES)
        try:
            self._receive = self._rtde_receive.RTDEReceiveInterface(cfg.host, self._hello.frequency_hz,
                                                                    RECEIVE_VARIABLES)
        except RuntimeError as exc:
            raise DeviceError(f"UR controller {cfg.host}: RTDE receive interface failed: {exc}") from None
        deadline = time.monotonic() + cfg.timeout_s
        while self._receive.getTimestamp() <= 0.0:
            if time.monotonic() > deadline:
                self.disconnect()
                raise DeviceError(f"UR controller {cfg.host}: no RTDE data within {cfg.timeout_s:g} s")
            time.sleep(0.005)
        self._mark_fresh()

    def connect(self) -> None:
        self.connect_readonly()
        if self._control is not None:
            return
        cfg = self.config
        try:
            self._control = self._rtde_control.RTDEControlInterface(cfg.host, self._hello.frequency_hz)
            if cfg.tcp_offset is not None:
                self._control.setTcp(list(cfg.tcp_offset))
        except RuntimeError as exc:
            self.disconnect()
            raise DeviceError(f"UR controller {cfg.host}: RTDE control interface failed ({exc}); "
                              f"{CONTROL_NEEDS}") from None

    def disconnect(self) -> None:
        control, receive, self._control, self._receive = self._control, self._receive, None, None
        for interface in (control, receive):
            if interface is not None:
                try:
                    interface.disconnect()
                except RuntimeError:
                    pass  # already gone; nothing left to release

    def __enter__(self) -> URArm:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    # reading ----------------------------------------------------------------------------------------------
    def _mark_fresh(self) -> None:
        self._last_timestamp, self._last_fresh = self._receive.getTimestamp(), time.monotonic()

    def _live_receive(self) -> Any:
        """The receive interface, after checking it is connected and its data still arrive."""
        if self._receive is None:
            raise DeviceError(f"UR controller {self.config.host}: not connected")
        if not self._receive.isConnected():
            raise DeviceError(f"UR controller {self.config.host}: lost the RTDE connection")
        if self._receive.getTimestamp() != self._last_timestamp:
            self._mark_fresh()
        elif time.monotonic() - self._last_fresh > self.config.timeout_s:
            raise DeviceError(f"UR controller {self.config.host}: no new RTDE data for "
                              f"{time.monotonic() - self._last_fresh:.1f} s (controller silent)")
        return self._receive

    def tcp_pose(self) -> Pose:
        vector = list(self._live_receive().getActualTCPPose())
        tilt_deg = math.degrees(tool_tilt_rad(vector))
        if tilt_deg > self.config.max_tilt_deg:
            raise DeviceError(f"UR controller {self.config.host}: the tool is tilted {tilt_deg:.1f}° from "
                              f"pointing down (max {self.config.max_tilt_deg:g}°); jog it to a top-down pose")
        return ur_pose_to_topdown(vector, self.config.base)

    def state(self) -> ArmState:
        if self._receive is None:
            return ArmState(connected=False, mode="disconnected")
        try:
            receive = self._live_receive()
        except DeviceError as exc:
            return ArmState(connected=False, mode="disconnected", detail=str(exc))
        robot_mode, safety_mode = receive.getRobotMode(), receive.getSafetyMode()
        bits = int(receive.getSafetyStatusBits())
        detail = (f"robot mode {ROBOT_MODES.get(robot_mode, robot_mode)}, "
                  f"safety {SAFETY_MODES.get(safety_mode, safety_mode)}")
        if bits & BIT_PROTECTIVE_STOPPED:
            return ArmState(True, "protective_stop", protective_stop=True, detail=detail)
        for bit, mode in ((BIT_EMERGENCY_STOPPED, "emergency_stop"), (BIT_SAFEGUARD_STOPPED, "safeguard_stop"),
                          (BIT_VIOLATION | BIT_FAULT, "fault")):
            if bits & bit:
                return ArmState(True, mode, detail=detail)
        return ArmState(True, ROBOT_MODES.get(robot_mode, f"mode_{robot_mode}"), detail=detail)

    def info(self) -> DeviceInfo:
        hello, cfg = self._hello, self.config
        details: dict[str, object] = {"host": cfg.host, "control": self._control is not None}
        if hello is not None:
            details["rtde_rate_hz"] = hello.frequency_hz
        if self._receive is not None:
            state = self.state()
            details["state"] = state.mode
            if state.connected:
                details["tcp_pose_base_m_rad"] = [round(v, 4) for v in self._receive.getActualTCPPose()]
        return DeviceInfo(kind="arm", driver="ur_rtde", model="Universal Robots (RTDE)",
                          version=f"controller {_version_text(hello.version)}" if hello else "", details=details)

    # motion -----------------------------------------------------------------------------------------------
    def move_linear(self, target: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        check_arm_move(target, speed_m_s, accel_m_s2, self.workspace, self.limits)
        if self._control is None:
            raise DeviceError(f"UR controller {self.config.host}: connected receive-only; moves need connect()")
        state = self.state()
        if state.mode != "running":
            raise DeviceError(f"UR controller {self.config.host}: refusing to move in state {state.mode} "
                              f"({state.detail})")
        vector = topdown_to_ur_pose(target, self.config.base)
        done = self._control.moveL(vector, speed_m_s, accel_m_s2, False)
        after = self.state()
        if after.protective_stop:
            raise DeviceError(f"UR controller {self.config.host}: protective stop during the move to "
                              f"({target.x_m:.3f}, {target.y_m:.3f}, {target.z_m:.3f}) m; clear it on the pendant")
        if not done:
            raise DeviceError(f"UR controller {self.config.host}: moveL did not complete ({after.detail})")

    def stop(self) -> None:
        if self._control is not None:
            self._control.stopL(self.config.stop_decel_m_s2, False)


def parse_ur_config(spec: DeviceSpec, rig_path: str) -> URConfig:
    allowed = ("host", "frequency_hz", "timeout_s", "base_in_world", "tcp_offset", "max_tilt_deg",
               "stop_decel_m_s2")
    params = DeviceParams(spec, rig_path, allowed)
    base_doc = spec.params.get("base_in_world", {}) or {}
    if not isinstance(base_doc, dict):
        raise params.error("base_in_world", "expected a mapping of x_m, y_m, z_m, yaw_rad")
    unknown = sorted(set(base_doc) - set(BaseInWorld.__dataclass_fields__))
    if unknown:
        raise params.error("base_in_world", f"'{unknown[0]}' is not a field (x_m, y_m, z_m, yaw_rad)")
    base_spec = DeviceParams(DeviceSpec(f"{spec.kind}.base_in_world", spec.driver, base_doc), rig_path)
    base = BaseInWorld(*(base_spec.number(k, 0.0) for k in ("x_m", "y_m", "z_m", "yaw_rad")))
    return URConfig(
        host=params.text("host"),
        frequency_hz=params.number("frequency_hz", positive=True) if params.has("frequency_hz") else None,
        timeout_s=params.number("timeout_s", 3.0, positive=True),
        base=base,
        tcp_offset=tuple(params.vector("tcp_offset", 6)) if params.has("tcp_offset") else None,
        max_tilt_deg=params.number("max_tilt_deg", 5.0, positive=True),
        stop_decel_m_s2=params.number("stop_decel_m_s2", 2.0, positive=True),
    )


@register("arm", "ur_rtde")
def build_ur_arm(spec: DeviceSpec, context: RigContext) -> URArm:
    config = parse_ur_config(spec, context.config.path)
    try:
        return URArm(config, context.config.workspace, context.config.limits)
    except ImportError:
        raise RigConfigError("devices.arm: driver 'ur_rtde' needs the optional extra: pip install 'clothcli[ur]'"
                             ) from None
