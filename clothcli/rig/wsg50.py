"""Weiss Robotics WSG 50 through its native binary command set over TCP (`driver: wsg50`; fields: Wsg50Config).

Why it is shaped like this: motion commands answer twice (E_CMD_PENDING now, the final status when the fingers
stop), and during a grasp the procedure asks for width and force at every GelSight frame. So replies are
demultiplexed by command id: a reply for another command that arrives while waiting is kept for its own caller,
and the grasp's final status is picked up by whichever call sees it. Every wait has a deadline; on a timeout, a
dropped link or a garbled frame the socket is closed (its stream can no longer be trusted) and a DeviceError
says what happened; connect() again to go on. Widths, speeds and forces outside the gripper's own limits
(read from it with Get System Limits at connect) are refused before anything is sent. Connecting moves
nothing; a gripper that is not referenced is homed right after, through the safety gate (`home_on_connect`).
"""

from __future__ import annotations

import math
import socket
import time
from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import dataclass

from clothcli.errors import DeviceError, SafetyError
from clothcli.rig import wsg50_protocol as wsg
from clothcli.rig.device import DeviceDriver
from clothcli.rig.driver_config import setting
from clothcli.rig.protocols import DeviceInfo, GripperMotion, GripperReading
from clothcli.rig.registry import register
from clothcli.rig.wsg50_protocol import Command, HomingDirection, Reply, StateFlag, Status

# final statuses of a motion that are an outcome, not a fault
_GRASP_NO_PART = Status.E_CMD_FAILED


@dataclass(frozen=True)
class Wsg50Config:
    """Weiss Robotics WSG 50 parallel gripper, its native binary command set over TCP."""

    host: str = setting(doc="the gripper's IP address or host name", example="192.168.1.20")
    port: int = setting(1000, doc="TCP port (the gripper's default)", minimum=1, maximum=65535)
    connect_timeout_s: float = setting(2.0, unit="s", doc="longest wait for the connection", positive=True)
    reply_timeout_s: float = setting(1.0, unit="s", doc="longest wait for a reply to a command", positive=True)
    motion_timeout_s: float = setting(30.0, unit="s", doc="longest wait for a motion's final status (homing, "
                                      "pre-position, release)", positive=True)
    grasp_part_width_mm: float = setting(0.0, unit="mm", doc="the grasp command's part width (0: close onto "
                                         "whatever is there)", minimum=0.0)
    homing_direction: HomingDirection = setting(HomingDirection.DEFAULT, doc="which end stop homing runs to")
    ack_fast_stop_on_connect: bool = setting(True, doc="acknowledge a FAST STOP a dropped link left (other faults "
                                             "are refused)")
    home_on_connect: bool = setting(True, doc="home an unreferenced gripper after connecting, through the gate "
                                    "(fingers move)")
    move_force_n: float = setting(20.0, unit="N", doc="force limit of pre-positions, releases, homing (<= "
                                  "limits.max_grip_force_n)", positive=True)


class Wsg50Gripper(DeviceDriver):
    where_format, link_attribute = "WSG 50 at {host}:{port}", "_sock"

    def __init__(self, config: Wsg50Config | str, port: int | None = None, *,
                 clock_s: Callable[[], float] = time.monotonic, **fields):
        """`Wsg50Gripper(Wsg50Config(...))`, or the config's fields: `Wsg50Gripper(host, port, reply_timeout_s=...)`."""
        if not isinstance(config, Wsg50Config):
            config = Wsg50Config(host=config, **({"port": port} if port is not None else {}), **fields)
        super().__init__(config)
        self.homing_pending = False  # connected unreferenced with home_on_connect: the gate homes it next
        self._force_limit_n: float | None = None  # as last read or set on the gripper
        self.clock_s = clock_s  # the gripper has no clock of its own: readings are stamped when their reply arrives
        self.limits: wsg.SystemLimits | None = None
        self.system_info: wsg.SystemInfo | None = None
        self._sock: socket.socket | None = None
        self._decoder = wsg.FrameDecoder()
        self._replies: dict[int, deque[Reply]] = defaultdict(deque)
        self._motion: int | None = None  # command id of the motion whose final reply is still due
        self._aborted: set[int] = set()  # motions we stopped: their E_CMD_ABORTED reply is expected, not a fault

    # --- connection ------------------------------------------------------------------------------------------

    def _open(self) -> None:
        try:
            self._sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout_s)
        except TimeoutError:
            raise DeviceError(f"{self.where}: no answer to the connection within {self.connect_timeout_s} s "
                              "(is the gripper on this network?)") from None
        except OSError as exc:
            raise DeviceError(f"{self.where}: cannot connect ({exc.strerror or exc}); "
                              "is the gripper on and the address right?") from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._decoder = wsg.FrameDecoder()
        self._replies.clear()
        self._motion, self._aborted = None, set()
        self.system_info = wsg.SystemInfo.unpack(self._command(wsg.simple(Command.GET_SYSTEM_INFO)).data)
        self.limits = wsg.SystemLimits.unpack(self._command(wsg.simple(Command.GET_SYSTEM_LIMITS)).data)
        state = self._state()
        if state & StateFlag.SF_FAST_STOP and self.ack_fast_stop_on_connect and not _faults(state, True):
            self._command(wsg.ack_fast_stop())
            state = self._state()
        if faults := _faults(state, False):
            raise DeviceError(f"{self.where}: the gripper reports {faults}; clear it at the gripper "
                              "(or set ack_fast_stop_on_connect) and connect again")
        self._force_limit_n = wsg.unpack_float(self._command(wsg.simple(Command.GET_FORCE_LIMIT)).data,
                                               "force limit")
        self.homing_pending = self.home_on_connect and not state & StateFlag.SF_REFERENCED

    def _release(self) -> None:
        """Stop a running motion, announce the disconnect (so the gripper does not FAST STOP)."""
        try:
            if self._motion is not None:
                self.stop()
            if self._sock is not None:
                self._command(wsg.simple(Command.DISCONNECT), timeout_s=min(self.reply_timeout_s, 0.5))
        except DeviceError:
            pass  # the link is going away either way

    def _drop(self) -> None:
        sock, self._sock = self._sock, None
        self._motion = None
        if sock is not None:
            try:
                sock.close()
            except OSError:
                pass

    def info(self) -> DeviceInfo:
        with self._lock:
            state = self._state()
            limits, sysinfo = self._need_limits(), self.system_info
            assert sysinfo is not None
            return DeviceInfo(
                kind="gripper", driver="wsg50", model=f"WSG 50 (type {sysinfo.device_type}, "
                f"hardware rev. {sysinfo.hardware_revision})", version=sysinfo.firmware,
                details={
                    "address": f"{self.host}:{self.port}", "serial": sysinfo.serial_number,
                    "stroke_mm": limits.stroke_mm,
                    "speed_mm_s": [limits.min_speed_mm_s, limits.max_speed_mm_s],
                    "force_n": [limits.min_force_n, limits.nominal_force_n],
                    "referenced": bool(state & StateFlag.SF_REFERENCED),
                    "state": ", ".join(f.name for f in StateFlag if f in state) or "none",
                },
            )

    # --- the Gripper protocol ----------------------------------------------------------------------------------

    @property
    def homing_motion(self) -> GripperMotion:
        """What homing does, for the safety gate: the fingers run to an end stop (fully open, or closed for
        the negative direction) at the gripper's own homing speed (at worst its fastest), with move_force_n."""
        limits = self._need_limits()
        width = 0.0 if self.homing_direction == HomingDirection.NEGATIVE else limits.stroke_mm
        return GripperMotion(width, limits.max_speed_mm_s, self.move_force_n)

    def home(self) -> None:
        with self._lock:
            self._settle_motion()
            self._use_force_limit(self.move_force_n)
            self._run_motion(wsg.homing(self.homing_direction), Command.HOMING)
            self.homing_pending = False

    def move_to(self, width_mm: float, speed_mm_s: float) -> None:
        with self._lock:
            self._check_width_speed(width_mm, speed_mm_s)
            self._settle_motion()
            self._use_force_limit(self.move_force_n)
            final = self._run_motion(wsg.preposition(width_mm, speed_mm_s, stop_on_block=True), Command.PREPOSITION,
                                     allowed=(Status.E_AXIS_BLOCKED,))
            if final.status == Status.E_AXIS_BLOCKED:
                width = wsg.unpack_float(self._command(wsg.query(Command.GET_OPENING_WIDTH)).data, "width")
                raise DeviceError(f"{self.where}: pre-position to {width_mm:.1f} mm stopped on an obstacle at "
                                  f"{width:.1f} mm")

    def start_grasp(self, speed_mm_s: float, force_limit_n: float) -> None:
        with self._lock:
            limits = self._need_limits()
            self._check_width_speed(self.grasp_part_width_mm, speed_mm_s)
            if not (math.isfinite(force_limit_n) and limits.min_force_n <= force_limit_n <= limits.nominal_force_n):
                raise SafetyError(f"refused grasp: force limit {force_limit_n} N outside the WSG 50's range "
                                  f"[{limits.min_force_n}, {limits.nominal_force_n}] N")
            self._settle_motion()
            self._use_force_limit(force_limit_n, always=True)
            self._begin_motion(wsg.grasp(self.grasp_part_width_mm, speed_mm_s), Command.GRASP)

    def read(self) -> GripperReading:
        """State, width and force, three queries; a motion's final status that came in meanwhile is checked.

        State first: once it says the fingers stopped, the width and force that follow are the final ones.
        """
        with self._lock:
            state = self._state()
            width_mm = wsg.unpack_float(self._command(wsg.query(Command.GET_OPENING_WIDTH)).data, "width")
            force_n = wsg.unpack_float(self._command(wsg.query(Command.GET_FORCE)).data, "force")
            time_s = self.clock_s()
            self._take_final()
            if faults := _faults(state, False):
                raise DeviceError(f"{self.where}: the gripper reports {faults} at {width_mm:.1f} mm")
            blocked = bool(state & (StateFlag.SF_BLOCKED_MINUS | StateFlag.SF_BLOCKED_PLUS))
            return GripperReading(width_mm=width_mm, force_n=force_n, moving=bool(state & StateFlag.SF_MOVING),
                                  blocked=blocked, time_s=time_s)

    def release(self, width_mm: float, speed_mm_s: float) -> None:
        with self._lock:
            self._check_width_speed(width_mm, speed_mm_s)
            if self._motion is not None:
                self.stop()
            self._use_force_limit(self.move_force_n)
            self._run_motion(wsg.release(width_mm, speed_mm_s), Command.RELEASE)

    def stop(self) -> None:
        with self._lock:
            self._halt(Command.STOP)

    def fast_stop(self) -> None:
        with self._lock:
            self._halt(Command.FAST_STOP)

    def _halt(self, command_id: int) -> None:
        """Stop or fast stop. The stopped motion's final reply (E_CMD_ABORTED, or a success that crossed the
        stop on the wire) is not a fault; anything it sent before our stop's reply is dropped."""
        stopped, self._motion = self._motion, None
        if stopped is not None:
            self._aborted.add(stopped)
        self._command(wsg.simple(command_id))
        if stopped is not None:
            self._replies[stopped].clear()

    def acknowledge_fast_stop(self) -> None:
        with self._lock:
            self._command(wsg.ack_fast_stop())

    # --- motions -------------------------------------------------------------------------------------------------

    def _use_force_limit(self, force_n: float, always: bool = False) -> None:
        """Set the gripper's force limit (it applies to every motion) unless it already holds this value."""
        limits = self._need_limits()
        if not (math.isfinite(force_n) and limits.min_force_n <= force_n <= limits.nominal_force_n):
            raise SafetyError(f"refused gripper command: force limit {force_n} N outside the WSG 50's range "
                              f"[{limits.min_force_n}, {limits.nominal_force_n}] N")
        if always or self._force_limit_n != force_n:
            self._command(wsg.set_force_limit(force_n))
            self._force_limit_n = force_n

    def _begin_motion(self, frame: bytes, command_id: int) -> None:
        if self._motion is not None:
            raise DeviceError(f"{self.where}: a {Command(self._motion).name.lower()} is still running")
        self._aborted.discard(command_id)
        first = self._command(frame, accept=(Status.E_CMD_PENDING,))
        self._motion = command_id if first.pending else None

    def _run_motion(self, frame: bytes, command_id: int, allowed: tuple[int, ...] = ()) -> Reply:
        """Send a motion and wait for its final status (blocking, up to motion_timeout_s)."""
        self._settle_motion()
        self._begin_motion(frame, command_id)
        if self._motion is None:
            return Reply(command_id, Status.E_SUCCESS, b"")
        final = self._await(command_id, self.motion_timeout_s, what=f"the end of {Command(command_id).name.lower()}")
        self._motion = None
        if final.status not in (Status.E_SUCCESS, *allowed):
            raise self._status_error(command_id, final.status)
        return final

    def _settle_motion(self) -> None:
        """Before a new motion: a finished one is consumed; one still running (a grasp holding on) is stopped."""
        self._take_final()
        if self._motion is not None:
            self.stop()

    def _take_final(self) -> None:
        """Consume the running motion's final reply if it has arrived; raise if it is a fault."""
        if self._motion is None or not self._replies[self._motion]:
            return
        final = self._replies[self._motion].popleft()
        command, self._motion = self._motion, None
        if final.status in (Status.E_SUCCESS, Status.E_AXIS_BLOCKED) or (
            command == Command.GRASP and final.status == _GRASP_NO_PART
        ):
            return
        raise self._status_error(command, final.status)

    # --- exchanges -----------------------------------------------------------------------------------------------

    def _state(self) -> StateFlag:
        return wsg.unpack_state(self._command(wsg.query(Command.GET_SYSTEM_STATE)).data)

    def _command(self, frame: bytes, accept: tuple[int, ...] = (), timeout_s: float | None = None) -> Reply:
        command_id = frame[3]
        self._send(frame, command_id)
        reply = self._await(command_id, self.reply_timeout_s if timeout_s is None else timeout_s,
                            what=f"{_name(command_id)}")
        if reply.status not in (Status.E_SUCCESS, *accept):
            raise self._status_error(command_id, reply.status)
        return reply

    def _send(self, frame: bytes, command_id: int) -> None:
        sock = self._need_socket()
        try:
            sock.sendall(frame)
        except OSError as exc:
            self._drop()
            raise DeviceError(f"{self.where}: connection lost sending {_name(command_id)} "
                              f"({exc.strerror or exc})") from None

    def _await(self, command_id: int, timeout_s: float, what: str) -> Reply:
        deadline = time.monotonic() + timeout_s
        queue = self._replies[command_id]
        while not queue:
            sock = self._need_socket()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self._drop()
                raise DeviceError(f"{self.where}: no reply to {what} within {timeout_s:g} s; "
                                  "the gripper is silent (connection closed)")
            sock.settimeout(remaining)
            try:
                data = sock.recv(4096)
            except TimeoutError:
                continue
            except OSError as exc:
                self._drop()
                raise DeviceError(f"{self.where}: connection lost waiting for {what} ({exc.strerror or exc})") from None
            if not data:
                self._drop()
                raise DeviceError(f"{self.where}: the gripper closed the connection while we waited for {what}")
            for frame in self._decoder.feed(data):
                self._route(frame)
        return queue.popleft()

    def _route(self, frame: wsg.Frame) -> None:
        if not frame.crc_ok:
            self._drop()
            raise DeviceError(f"{self.where}: reply to {_name(frame.command_id)} failed its checksum "
                              "(noisy link?); connection closed")
        try:
            reply = wsg.parse_reply(frame)
        except wsg.FrameError as exc:
            self._drop()
            raise DeviceError(f"{self.where}: {exc}") from None
        if reply.command_id in self._aborted and reply.status == Status.E_CMD_ABORTED:
            self._aborted.discard(reply.command_id)
            return
        self._replies[reply.command_id].append(reply)

    def _need_socket(self) -> socket.socket:
        if self._sock is None:
            raise self.not_connected()
        return self._sock

    def _need_limits(self) -> wsg.SystemLimits:
        self._need_socket()
        assert self.limits is not None
        return self.limits

    def _check_width_speed(self, width_mm: float, speed_mm_s: float) -> None:
        limits = self._need_limits()
        if not (math.isfinite(width_mm) and 0.0 <= width_mm <= limits.stroke_mm):
            raise SafetyError(f"refused gripper command: width {width_mm} mm outside the WSG 50's stroke "
                              f"[0, {limits.stroke_mm}] mm")
        if not (math.isfinite(speed_mm_s) and limits.min_speed_mm_s <= speed_mm_s <= limits.max_speed_mm_s):
            raise SafetyError(f"refused gripper command: speed {speed_mm_s} mm/s outside the WSG 50's range "
                              f"[{limits.min_speed_mm_s}, {limits.max_speed_mm_s}] mm/s")

    def _status_error(self, command_id: int, status: int) -> DeviceError:
        return DeviceError(f"{self.where}: {_name(command_id)} failed: {wsg.describe_status(status)}")


def _name(command_id: int) -> str:
    try:
        return Command(command_id).name.lower().replace("_", " ")
    except ValueError:
        return f"command 0x{command_id:02X}"


def _faults(state: StateFlag, ignore_fast_stop: bool) -> str:
    names = [text for flag, text in wsg.FAULT_FLAGS.items()
             if flag in state and not (ignore_fast_stop and flag == StateFlag.SF_FAST_STOP)]
    return ", ".join(names)


@register("gripper", "wsg50", Wsg50Config)
def build_wsg50(config: Wsg50Config, context) -> Wsg50Gripper:
    return Wsg50Gripper(config, clock_s=context.clock_s)
