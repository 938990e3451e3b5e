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

Never hanging, never crashing clothcli. ur_rtde runs in child processes (rig/ur_worker.py: one for the
receive interface, one for the control interface) behind a request/reply channel with a deadline on every
call, so a controller that hangs ur_rtde (its constructors hold the GIL and wait without a timeout; moveL
waits as long as the controller does not say "done") or makes it abort (a malformed packet: std::length_error
on its receive thread) costs a killed child and one DeviceError line, never the process. Before ur_rtde
sees a controller, this driver runs the RTDE handshake itself with an overall deadline (version, controller
version, output recipe, start, first data package, pause), and before the control interface, the dashboard
server (29999: banner, remote control on an e-Series) and the script port (30003, where ur_rtde 1.6.5 uploads
its control script; found by listening). A move gets a deadline from its length, speed and acceleration plus
`timeout_s`; one that overruns it is stopped (a `stopl` program sent to the script port, which works while
ur_rtde is hung) before the error is raised. A controller that goes silent later is caught by the TCP pose's
timestamp not advancing within `timeout_s`; a dropped connection by isConnected().

Tested here against a loopback controller (clothcli/testing/peers/rtde_peer.py with ur_program.py and
ur_ports.py) with the real ur_rtde library: the receive side, the handshake, real moveL and stopL through the
control interface (the peer's TCP moves), a protective stop during a move, and every hostile case (a silent
peer, one that streams but never acknowledges a pause, one silent after the handshake, a malformed recipe
reply, an undersized packet that aborts ur_rtde, a reset mid-stream, a silent dashboard, local control, a
script that never starts, a moveL that never ends). NOT tested without a controller: the real control
script's behaviour beyond the registers ur_rtde uses here, setTcp's effect, and real motion.
"""

from __future__ import annotations

import importlib.util
import math
import socket
import struct
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from clothcli.errors import DeviceError
from clothcli.rig import rtde_wire as wire
from clothcli.rig.config import Limits, Workspace
from clothcli.rig.device import DeviceDriver
from clothcli.rig.driver_config import read_host, setting
from clothcli.rig.protocols import ArmState, DeviceInfo, Pose
from clothcli.rig.registry import RigContext, missing_extra, register
from clothcli.rig.safety import check_arm_move
from clothcli.rig.ur_worker import URWorker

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
DASHBOARD_PORT, SCRIPT_PORT = 29999, 30003  # ur_rtde 1.6.5 uploads its control script to 30003
CONTROL_NEEDS = ("the control interface needs the dashboard server (port 29999), remote control mode on an "
                 "e-Series, and uploads a URScript program (port 30003)")


# --- pose conversion (pure) --------------------------------------------------------------------------------
@dataclass(frozen=True)
class BaseInWorld:
    """Where the robot base sits in the world frame: position (m) and yaw about the vertical (rad)."""

    x_m: float = setting(0.0, unit="m", doc="base origin, world x")
    y_m: float = setting(0.0, unit="m", doc="base origin, world y")
    z_m: float = setting(0.0, unit="m", doc="base origin above the table surface")
    yaw_rad: float = setting(0.0, unit="rad", doc="heading of the base x axis in the world frame")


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
    """The full RTDE receive handshake, all of it within `timeout_s`; proves the controller answers before
    ur_rtde runs."""
    where = f"UR controller {host}:{port}"
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except OSError as exc:
        raise DeviceError(f"{where}: cannot connect to RTDE ({exc.strerror or exc}); is the arm on and the IP "
                          f"right?") from None
    try:
        step = "protocol version"
        sock.sendall(wire.encode(wire.REQUEST_PROTOCOL_VERSION, struct.pack(">H", wire.PROTOCOL_VERSION)))
        if not _reply(sock, wire.REQUEST_PROTOCOL_VERSION, deadline)[0]:
            raise DeviceError(f"{where}: controller refused RTDE protocol version 2 (needs CB3 3.5+ or e-Series)")
        step = "controller version"
        sock.sendall(wire.encode(wire.GET_URCONTROL_VERSION))
        version = struct.unpack(">IIII", _reply(sock, wire.GET_URCONTROL_VERSION, deadline)[:16])
        rate_hz = frequency_hz if frequency_hz is not None else (500.0 if version[0] > 3 else 125.0)
        step = "output recipe"
        sock.sendall(wire.encode_setup_outputs(rate_hz, variables))
        recipe = _reply(sock, wire.CONTROL_PACKAGE_SETUP_OUTPUTS, deadline)
        types = recipe[1:].decode().split(",")
        if len(types) != len(variables):
            raise ValueError(f"recipe reply lists {len(types)} types for {len(variables)} variables")
        missing = [name for name, kind in zip(variables, types, strict=True) if kind not in wire.TYPE_FORMATS]
        if recipe[0] == 0 or missing:
            raise DeviceError(f"{where}: controller {_version_text(version)} does not offer RTDE outputs "
                              f"{', '.join(missing) or variables} at {rate_hz:g} Hz")
        step = "start"
        sock.sendall(wire.encode(wire.CONTROL_PACKAGE_START))
        if not _reply(sock, wire.CONTROL_PACKAGE_START, deadline)[0]:
            raise DeviceError(f"{where}: controller refused to start RTDE streaming")
        step = "first data package"
        data = _reply(sock, wire.DATA_PACKAGE, deadline)
        values = dict(zip(variables, wire.decode_values(types, data[1:]), strict=True))
        step = "pause"
        sock.sendall(wire.encode(wire.CONTROL_PACKAGE_PAUSE))
        _reply(sock, wire.CONTROL_PACKAGE_PAUSE, deadline)
        return ControllerHello(version, rate_hz, values)
    except TimeoutError:
        raise DeviceError(f"{where}: no answer to the RTDE {step} request within {timeout_s:g} s") from None
    except (ConnectionError, OSError, ValueError, UnicodeDecodeError, struct.error) as exc:
        raise DeviceError(f"{where}: RTDE {step} failed ({exc})") from None
    finally:
        sock.close()


def _reply(sock: socket.socket, expected: str, deadline: float) -> bytes:
    """The payload of the next packet of this type before `deadline`; text messages and data packages in
    between are skipped, but never past the deadline (a controller may stream and never answer)."""
    while True:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError
        sock.settimeout(remaining)
        packet_type, payload = wire.read_packet(sock)
        if packet_type == expected:
            if not payload:
                raise ValueError(f"empty '{expected}' reply")
            return payload
        if packet_type not in (wire.TEXT_MESSAGE, wire.DATA_PACKAGE):
            raise ValueError(f"expected an '{expected}' packet, got '{packet_type}'")


def control_preflight(host: str, timeout_s: float, e_series: bool) -> None:
    """Before ur_rtde's control interface: the dashboard server answers (and, on an e-Series, says the arm is
    in remote control) and the script port accepts, all within `timeout_s`."""
    where = f"UR controller {host}"
    deadline = time.monotonic() + timeout_s
    step = f"the dashboard server (port {DASHBOARD_PORT})"
    try:
        with socket.create_connection((host, DASHBOARD_PORT), timeout=timeout_s) as sock:
            banner = _read_text_line(sock, deadline)
            if "dashboard server" not in banner.lower():
                raise DeviceError(f"{where}: port {DASHBOARD_PORT} answered {banner[:60]!r}, not the dashboard "
                                  "server")
            if e_series:
                sock.sendall(b"is in remote control\n")
                if _read_text_line(sock, deadline).strip().lower() != "true":
                    raise DeviceError(f"{where}: the arm is in local control; switch it to remote control on the "
                                      "teach pendant (the control interface needs it)")
        step = f"the script port ({SCRIPT_PORT})"
        remaining = max(deadline - time.monotonic(), 0.01)
        socket.create_connection((host, SCRIPT_PORT), timeout=remaining).close()
    except TimeoutError:
        raise DeviceError(f"{where}: {step} did not answer within {timeout_s:g} s; {CONTROL_NEEDS}") from None
    except OSError as exc:
        raise DeviceError(f"{where}: cannot reach {step} ({exc.strerror or exc}); {CONTROL_NEEDS}") from None


def _read_text_line(sock: socket.socket, deadline: float) -> str:
    data = b""
    while b"\n" not in data:
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise TimeoutError
        sock.settimeout(remaining)
        chunk = sock.recv(1024)
        if not chunk:
            raise ConnectionError("the peer closed the connection")
        data += chunk
        if len(data) > 4096:
            raise ConnectionError("no line end in 4 KiB")
    return data.split(b"\n", 1)[0].decode(errors="replace")


def move_duration_s(start: Pose, target: Pose, speed_m_s: float, accel_m_s2: float) -> float:
    """How long a linear move takes at most: the path at `speed_m_s` plus the ramps. A pure turn about the
    vertical is timed as if its angle in radians were metres (the controller's movel treats it so)."""
    distance = math.dist((start.x_m, start.y_m, start.z_m), (target.x_m, target.y_m, target.z_m))
    turn = abs(_wrap_angle(target.yaw_rad - start.yaw_rad))
    return max(distance, turn) / speed_m_s + speed_m_s / accel_m_s2


def _version_text(version: tuple[int, ...]) -> str:
    return ".".join(str(v) for v in version)


# --- the driver --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class URConfig:
    """Universal Robots arm (CB3 3.5+ or e-Series) through ur_rtde; needs the extra clothcli[ur]."""

    host: str = setting(doc="the controller's IP address (RTDE's port 30004 is fixed)", read=read_host,
                        example="192.168.1.10")
    frequency_hz: float | None = setting(None, unit="Hz", doc="RTDE rate (unset: 500 on an e-Series, 125 on a CB3)",
                                         positive=True, example=125)
    timeout_s: float = setting(3.0, unit="s", doc="handshakes, each ur_rtde call, the longest gap in the data, a "
                               "move's margin", positive=True)
    control_timeout_s: float = setting(10.0, unit="s", doc="the control interface's start (ur_rtde waits up to "
                                       "5 s for its script)", positive=True)
    base: BaseInWorld = setting(BaseInWorld(), doc="where the robot base sits (its z axis vertical)",
                                key="base_in_world")
    tcp_offset: tuple[float, float, float, float, float, float] | None = setting(
        None, unit="m/rad", doc="flange to fingertip centre [x, y, z, rx, ry, rz] (unset: the pendant's)",
        example=[0.0, 0.0, 0.21, 0.0, 0.0, 0.0])
    max_tilt_deg: float = setting(5.0, unit="deg", doc="refuse a TCP pose tilted more than this from pointing "
                                  "down", positive=True)
    stop_decel_m_s2: float = setting(2.0, unit="m/s²", doc="deceleration of stop()", positive=True)


class URArm(DeviceDriver):
    """One UR arm; connect() takes control (receive + control), connect_readonly() only listens."""

    where_format, link_attribute = "UR controller {host}", "_receive"

    def __init__(self, config: URConfig, workspace: Workspace, limits: Limits):
        super().__init__(config)
        self.workspace, self.limits = workspace, limits
        self._receive: URWorker | None = None
        self._control: URWorker | None = None
        self._hello: ControllerHello | None = None
        self._last_timestamp = -1.0
        self._last_fresh = 0.0

    # connection -------------------------------------------------------------------------------------------
    def connect_readonly(self) -> None:
        """Receive interface only: reads pose and state, can never move the arm (what `rig check` uses)."""
        super().connect()

    def _open(self) -> None:
        cfg = self.config
        self._hello = rtde_preflight(cfg.host, wire.RTDE_PORT, cfg.timeout_s, cfg.frequency_hz, RECEIVE_VARIABLES)
        self._receive = self._start_worker("receive interface", "open_receive", cfg.timeout_s,
                                           "the RTDE receive interface", host=cfg.host,
                                           frequency_hz=self._hello.frequency_hz, variables=RECEIVE_VARIABLES)
        deadline = time.monotonic() + cfg.timeout_s
        while self._snapshot()["timestamp"] <= 0.0:
            if time.monotonic() > deadline:
                raise DeviceError(f"{self.where}: no RTDE data within {cfg.timeout_s:g} s")
            time.sleep(0.005)
        self._mark_fresh(self._snapshot())

    def connect(self) -> None:
        """Receive and control interfaces: takes control of the arm."""
        with self._lock:
            self.connect_readonly()
            if self._control is not None:
                return
            cfg = self.config
            try:
                control_preflight(cfg.host, cfg.timeout_s, e_series=self._hello.version[0] >= 5)
                self._control = self._start_worker(
                    "control interface", "open_control", cfg.control_timeout_s,
                    "the RTDE control interface (script upload)", host=cfg.host,
                    frequency_hz=self._hello.frequency_hz,
                    tcp_offset=list(cfg.tcp_offset) if cfg.tcp_offset is not None else None)
            except BaseException:
                self._drop()
                raise

    def _start_worker(self, name: str, op: str, timeout_s: float, what: str, **args) -> URWorker:
        worker = URWorker(self.where, name).start()
        try:
            worker.call(op, timeout_s, what=what, **args)
        except DeviceError as exc:
            worker.kill()
            if type(exc) is DeviceError and name == "control interface":  # ur_rtde refused, with a reason
                detail = str(exc).removeprefix(f"{self.where}: ")
                raise DeviceError(f"{self.where}: RTDE control interface failed ({detail}); {CONTROL_NEEDS}"
                                  ) from None
            raise
        return worker

    def _drop(self) -> None:
        control, receive, self._control, self._receive = self._control, self._receive, None, None
        for worker in (control, receive):
            if worker is not None:
                worker.close()  # disconnects ur_rtde in the child; kills it if that hangs

    # reading ----------------------------------------------------------------------------------------------
    def _snapshot(self) -> dict:
        if self._receive is None:
            raise self.not_connected()
        return self._receive.call("snapshot", self.config.timeout_s, what="reading the RTDE data")

    def _mark_fresh(self, snap: dict) -> None:
        self._last_timestamp, self._last_fresh = snap["timestamp"], time.monotonic()

    def _live(self) -> dict:
        """The latest RTDE values, after checking the connection holds and its data still arrive."""
        snap = self._snapshot()
        if not snap["connected"]:
            raise DeviceError(f"{self.where}: lost the RTDE connection")
        if snap["timestamp"] != self._last_timestamp:
            self._mark_fresh(snap)
        elif time.monotonic() - self._last_fresh > self.config.timeout_s:
            raise DeviceError(f"{self.where}: no new RTDE data for {time.monotonic() - self._last_fresh:.1f} s "
                              "(controller silent)")
        return snap

    def tcp_pose(self) -> Pose:
        vector = list(self._live()["pose"])
        tilt_deg = math.degrees(tool_tilt_rad(vector))
        if tilt_deg > self.config.max_tilt_deg:
            raise DeviceError(f"{self.where}: the tool is tilted {tilt_deg:.1f}° from pointing down "
                              f"(max {self.config.max_tilt_deg:g}°); jog it to a top-down pose")
        return ur_pose_to_topdown(vector, self.config.base)

    def state(self) -> ArmState:
        if self._receive is None:
            return ArmState(connected=False, mode="disconnected")
        try:
            snap = self._live()
        except DeviceError as exc:
            return ArmState(connected=False, mode="disconnected", detail=str(exc))
        robot_mode, safety_mode, bits = snap["robot_mode"], snap["safety_mode"], snap["safety_bits"]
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
                details["tcp_pose_base_m_rad"] = [round(v, 4) for v in self._snapshot()["pose"]]
        return DeviceInfo(kind="arm", driver="ur_rtde", model="Universal Robots (RTDE)",
                          version=f"controller {_version_text(hello.version)}" if hello else "", details=details)

    # motion -----------------------------------------------------------------------------------------------
    def move_linear(self, target: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        check_arm_move(target, speed_m_s, accel_m_s2, self.workspace, self.limits)
        self.require_connected()
        if self._control is None:
            raise DeviceError(f"{self.where}: connected receive-only; moves need connect()")
        state = self.state()
        if state.mode != "running":
            raise DeviceError(f"{self.where}: refusing to move in state {state.mode} ({state.detail})")
        deadline_s = 1.5 * move_duration_s(self.tcp_pose(), target, speed_m_s, accel_m_s2) + self.config.timeout_s
        to = f"({target.x_m:.3f}, {target.y_m:.3f}, {target.z_m:.3f}) m"
        try:
            done = self._control.call("move_l", deadline_s, what=f"moveL to {to}",
                                      pose=topdown_to_ur_pose(target, self.config.base), speed_m_s=speed_m_s,
                                      accel_m_s2=accel_m_s2)
        except DeviceError as exc:
            stopped = self._emergency_stop()
            if self._settled_state().protective_stop:
                raise DeviceError(f"{self.where}: protective stop during the move to {to}; clear it on the "
                                  "pendant") from None
            raise DeviceError(f"{exc}; {stopped}") from None
        after = self.state() if done else self._settled_state()
        if after.protective_stop:
            raise DeviceError(f"{self.where}: protective stop during the move to {to}; clear it on the pendant")
        if not done:
            raise DeviceError(f"{self.where}: moveL did not complete ({after.detail})")

    def _settled_state(self, wait_s: float = 0.5) -> ArmState:
        """The state after a move ended early: the receive stream may lag the controller's reason (a
        protective stop) by a few packages, so wait a moment for a state other than running."""
        deadline = time.monotonic() + min(wait_s, self.config.timeout_s)
        state = self.state()
        while state.mode == "running" and time.monotonic() < deadline:
            time.sleep(0.01)
            state = self.state()
        return state

    def stop(self) -> None:
        if self._control is None:
            return
        try:
            self._control.call("stop_l", self.config.timeout_s, what="stopL", decel_m_s2=self.config.stop_decel_m_s2)
        except DeviceError as exc:
            raise DeviceError(f"{exc}; {self._emergency_stop()}") from None

    def _emergency_stop(self) -> str:
        """stopl through a program of its own on the script port, which works while ur_rtde hangs or is gone.

        It replaces ur_rtde's control script on the controller, so the control interface is closed too."""
        control, self._control = self._control, None
        if control is not None:
            control.kill()
        decel = self.config.stop_decel_m_s2
        program = f"def clothcli_stop():\n  stopl({decel:g})\nend\n"
        try:
            with socket.create_connection((self.config.host, SCRIPT_PORT), timeout=self.config.timeout_s) as sock:
                sock.sendall(program.encode())
        except OSError as exc:
            return f"the stop could not be sent ({exc.strerror or exc}): stop the arm at the pendant"
        return f"stopped the arm (stopl {decel:g} m/s² to port {SCRIPT_PORT}); connect again to move"


@register("arm", "ur_rtde", URConfig)
def build_ur_arm(config: URConfig, context: RigContext) -> URArm:
    if importlib.util.find_spec("rtde_receive") is None or importlib.util.find_spec("rtde_control") is None:
        raise missing_extra("arm", "ur_rtde", "ur")
    return URArm(config, context.config.workspace, context.config.limits)
