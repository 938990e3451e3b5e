"""A WSG 50 on loopback: a TCP server speaking the gripper's binary command set, frame for frame.

It checks every frame's CRC (a bad one is answered E_CHECKSUM_ERROR), answers each command as the
command set reference manual describes (parameter checks, E_NOT_INITIALIZED before homing, E_ACCESS_DENIED
in FAST STOP, E_RANGE_ERROR outside the system limits), and runs motion commands the way the gripper does:
E_CMD_PENDING at once, the final status (E_SUCCESS, E_AXIS_BLOCKED, E_CMD_FAILED "no part found",
E_CMD_ABORTED) in a second reply with the same command id when the fingers stop. A dropped connection without
a disconnect announcement puts it in FAST STOP, as the real gripper does.

Its fingers are a KinematicFinger by default or a WorldFinger (the simulator's garment) - see finger.py.
Test hooks: `silent` (accepts and reads, never answers), `drop_after_frames`, `status_override`
(answer a command id with a given status), `final_status_override` (a motion's final status).
Not modelled: value auto-update streams (answered E_FEATURE_NOT_SUPPORTED), Get Speed (answers 0), scripting,
the finger ports.

Run it by hand: `python -m clothcli.testing.peers.wsg50_peer --host 127.0.0.2 --port 1000`.
"""

from __future__ import annotations

import argparse
import select
import socket
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

from clothcli.rig.wsg50_protocol import (
    AUTO_UPDATE,
    FAST_STOP_ACK_KEY,
    PREPOSITION_RELATIVE,
    WSG50_LIMITS,
    Command,
    Frame,
    FrameDecoder,
    HomingDirection,
    StateFlag,
    Status,
    SystemInfo,
    SystemLimits,
    encode_reply,
)
from clothcli.testing.peers.finger import Finger, KinematicFinger
from clothcli.testing.peers.foreground import serve_in_foreground

DEFAULT_PORT = 1000
HOMING_SPEED_MM_S = 200.0
# grasping states (Get Grasping State, 0x41)
GRASP_IDLE, GRASP_GRASPING, GRASP_NO_PART, GRASP_HOLDING, GRASP_RELEASING = 0, 1, 2, 4, 5
QUERY_PAYLOAD = 3  # flags u8 + period u16
_FLOAT = struct.Struct("<f")


@dataclass
class _Pending:
    command_id: int


@dataclass
class PeerState:
    """What the gripper itself holds, shared by every connection."""

    referenced: bool
    force_limit_n: float
    accel_mm_s2: float = 2000.0
    fast_stop: bool = False
    axis_stopped: bool = False
    target_reached: bool = False
    grasping_state: int = GRASP_IDLE
    pending: _Pending | None = None
    checksum_errors: int = 0
    frames: list[Frame] = field(default_factory=list)


class Wsg50Peer:
    def __init__(self, host: str = "127.0.0.2", port: int = 0, finger: Finger | None = None,
                 limits: SystemLimits = WSG50_LIMITS, referenced: bool = True,
                 info: SystemInfo = SystemInfo(device_type=1, hardware_revision=2, firmware_version=0x4020,
                                               serial_number=50_000_001),
                 silent: bool = False, drop_after_frames: int | None = None,
                 status_override: dict[int, int] | None = None, final_status_override: dict[int, int] | None = None,
                 tick_s: float = 0.002):
        self.host, self.port = host, port
        self.finger: Finger = finger if finger is not None else KinematicFinger(width_mm=limits.stroke_mm)
        self.limits, self.info = limits, info
        self.silent, self.drop_after_frames = silent, drop_after_frames
        self.status_override = dict(status_override or {})
        self.final_status_override = dict(final_status_override or {})
        self.tick_s = tick_s
        self.state = PeerState(referenced=referenced, force_limit_n=limits.nominal_force_n)
        self._lock = threading.RLock()
        self._listener: socket.socket | None = None
        self._client: socket.socket | None = None
        self._running = threading.Event()
        self._thread: threading.Thread | None = None

    # --- lifecycle -----------------------------------------------------------------------------------------

    @property
    def address(self) -> tuple[str, int]:
        return self.host, self.port

    def start(self) -> Wsg50Peer:
        listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind((self.host, self.port))
        listener.listen(1)
        self.port = listener.getsockname()[1]
        self._listener = listener
        self._running.set()
        self._thread = threading.Thread(target=self._accept_loop, name=f"wsg50-peer-{self.port}", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._running.clear()
        self.drop_clients()
        if self._listener is not None:
            _close(self._listener)
            self._listener = None
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None

    def drop_clients(self) -> None:
        """Cut the current connection as a pulled cable would (no announcement on either side)."""
        with self._lock:
            if self._client is not None:
                try:
                    self._client.shutdown(socket.SHUT_RDWR)  # the serving thread sees the end and closes it
                except OSError:
                    pass

    def __enter__(self) -> Wsg50Peer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # --- serving -------------------------------------------------------------------------------------------

    def _accept_loop(self) -> None:
        while self._running.is_set():
            listener = self._listener
            if listener is None:
                return
            try:
                ready, _, _ = select.select([listener], [], [], 0.05)
                if not ready:
                    continue
                client, _ = listener.accept()
            except (OSError, ValueError):
                return
            with self._lock:
                self._client = client
            try:
                announced = self._serve(client)
            except (OSError, ValueError):
                announced = False
            with self._lock:
                self._client = None
                _close(client)
                if not announced and self._running.is_set():
                    self._enter_fast_stop()

    def _serve(self, client: socket.socket) -> bool:
        """Serve one connection; True when it ended with a disconnect announcement."""
        decoder = FrameDecoder()
        received = 0
        while self._running.is_set():
            ready, _, _ = select.select([client], [], [], self.tick_s)
            if ready:
                data = client.recv(4096)
                if not data:
                    return False
                if self.silent:
                    continue
                for frame in decoder.feed(data):
                    received += 1
                    if self.drop_after_frames is not None and received > self.drop_after_frames:
                        return False
                    if not frame.crc_ok:
                        with self._lock:
                            self.state.checksum_errors += 1
                        client.sendall(encode_reply(frame.command_id, Status.E_CHECKSUM_ERROR))
                        continue
                    with self._lock:
                        self.state.frames.append(frame)
                        # a motion that ended by now sends its final reply right behind this answer
                        replies = [*self._answer(frame), self._finish_motion()]
                    client.sendall(b"".join(replies))
                    if frame.command_id == Command.DISCONNECT:
                        return True
            elif self.finger.realtime and not self.silent:
                with self._lock:
                    final = self._finish_motion()
                if final:
                    client.sendall(final)
        return True

    # --- the gripper's behaviour -----------------------------------------------------------------------------

    def _enter_fast_stop(self) -> None:
        self.finger.halt()
        self.state.pending = None
        self.state.fast_stop = True

    def _abort_pending(self) -> bytes:
        pending, self.state.pending = self.state.pending, None
        self.finger.halt()
        return encode_reply(pending.command_id, Status.E_CMD_ABORTED) if pending else b""

    def _finish_motion(self) -> bytes:
        pending = self.state.pending
        if pending is None:
            return b""
        reading = self.finger.sample()
        if reading.moving:
            return b""
        self.state.pending = None
        command = pending.command_id
        status = Status.E_SUCCESS
        if command == Command.HOMING:
            self.state.referenced = True
        elif command == Command.PREPOSITION and reading.blocked:
            status = Status.E_AXIS_BLOCKED
        elif command == Command.GRASP:
            self.state.grasping_state = GRASP_HOLDING if reading.blocked else GRASP_NO_PART
            status = Status.E_SUCCESS if reading.blocked else Status.E_CMD_FAILED
        elif command == Command.RELEASE:
            self.state.grasping_state = GRASP_IDLE
        self.state.target_reached = status == Status.E_SUCCESS and command != Command.GRASP
        status = self.final_status_override.get(command, status)
        return encode_reply(command, status)

    def _answer(self, frame: Frame) -> list[bytes]:
        cid, payload = frame.command_id, frame.payload
        if cid in self.status_override:
            return [encode_reply(cid, self.status_override[cid])]
        handler = _HANDLERS.get(cid)
        if handler is None:
            return [encode_reply(cid, Status.E_CMD_UNKNOWN)]
        expected = _PAYLOAD_SIZES.get(cid)
        if expected is not None and len(payload) != expected:
            status = Status.E_NO_PARAM_EXPECTED if expected == 0 else Status.E_CMD_FORMAT_ERROR
            return [encode_reply(cid, status)]
        return handler(self, cid, payload)

    def _motion_refused(self, cid: int) -> int | None:
        if self.state.fast_stop:
            return Status.E_ACCESS_DENIED
        if self.state.pending is not None:
            return Status.E_ALREADY_RUNNING
        if cid != Command.HOMING and not self.state.referenced:
            return Status.E_NOT_INITIALIZED
        return None

    def _speed_ok(self, speed_mm_s: float) -> bool:
        return self.limits.min_speed_mm_s <= speed_mm_s <= self.limits.max_speed_mm_s

    def _width_ok(self, width_mm: float) -> bool:
        return 0.0 <= width_mm <= self.limits.stroke_mm

    def _begin(self, cid: int) -> list[bytes]:
        self.state.pending = _Pending(cid)
        self.state.axis_stopped = self.state.target_reached = False
        return [encode_reply(cid, Status.E_CMD_PENDING)]

    def _homing(self, cid: int, payload: bytes) -> list[bytes]:
        if (refused := self._motion_refused(cid)) is not None:
            return [encode_reply(cid, refused)]
        if payload[0] not in tuple(HomingDirection):
            return [encode_reply(cid, Status.E_INVALID_PARAMETER)]
        target = 0.0 if payload[0] == HomingDirection.NEGATIVE else self.limits.stroke_mm
        self.finger.position(target, HOMING_SPEED_MM_S, self.state.force_limit_n)
        return self._begin(cid)

    def _checked_motion(self, cid: int, width_mm: float, speed_mm_s: float, move: Callable[[], None],
                        grasping_state: int | None = None) -> list[bytes]:
        """The checks every motion command gets, in the gripper's order; then start it and answer PENDING."""
        if (refused := self._motion_refused(cid)) is not None:
            return [encode_reply(cid, refused)]
        if not (self._width_ok(width_mm) and self._speed_ok(speed_mm_s)):
            return [encode_reply(cid, Status.E_RANGE_ERROR)]
        move()
        if grasping_state is not None:
            self.state.grasping_state = grasping_state
        return self._begin(cid)

    def _preposition(self, cid: int, payload: bytes) -> list[bytes]:
        flags, width, speed = struct.unpack("<Bff", payload)
        if flags & PREPOSITION_RELATIVE:
            width += self.finger.sample().width_mm
        return self._checked_motion(cid, width, speed,
                                    lambda: self.finger.position(width, speed, self.state.force_limit_n))

    def _grasp(self, cid: int, payload: bytes) -> list[bytes]:
        part_width, speed = struct.unpack("<ff", payload)
        return self._checked_motion(cid, part_width, speed,
                                    lambda: self.finger.close(speed, self.state.force_limit_n), GRASP_GRASPING)

    def _release(self, cid: int, payload: bytes) -> list[bytes]:
        width, speed = struct.unpack("<ff", payload)
        return self._checked_motion(cid, width, speed,
                                    lambda: self.finger.position(width, speed, self.state.force_limit_n),
                                    GRASP_RELEASING)

    def _stop(self, cid: int, payload: bytes) -> list[bytes]:
        aborted = self._abort_pending()
        self.state.axis_stopped = True
        return [aborted, encode_reply(cid, Status.E_SUCCESS)]

    def _fast_stop(self, cid: int, payload: bytes) -> list[bytes]:
        aborted = self._abort_pending()
        self.state.fast_stop = True
        return [aborted, encode_reply(cid, Status.E_SUCCESS)]

    def _ack_fast_stop(self, cid: int, payload: bytes) -> list[bytes]:
        if payload != FAST_STOP_ACK_KEY:
            return [encode_reply(cid, Status.E_CMD_FORMAT_ERROR)]
        self.state.fast_stop = False
        return [encode_reply(cid, Status.E_SUCCESS)]

    def _set_force_limit(self, cid: int, payload: bytes) -> list[bytes]:
        (force,) = _FLOAT.unpack(payload)
        if not self.limits.min_force_n <= force <= self.limits.overdrive_force_n:
            return [encode_reply(cid, Status.E_RANGE_ERROR)]
        if self.state.pending is not None:
            return [encode_reply(cid, Status.E_ALREADY_RUNNING)]
        self.state.force_limit_n = force
        return [encode_reply(cid, Status.E_SUCCESS)]

    def _set_acceleration(self, cid: int, payload: bytes) -> list[bytes]:
        (accel,) = _FLOAT.unpack(payload)
        if not self.limits.min_accel_mm_s2 <= accel <= self.limits.max_accel_mm_s2:
            return [encode_reply(cid, Status.E_RANGE_ERROR)]
        self.state.accel_mm_s2 = accel
        return [encode_reply(cid, Status.E_SUCCESS)]

    def _value(self, cid: int, payload: bytes) -> list[bytes]:
        if payload[0] & AUTO_UPDATE:
            return [encode_reply(cid, Status.E_FEATURE_NOT_SUPPORTED)]
        reading = self.finger.sample()
        if cid == Command.GET_SYSTEM_STATE:
            data = struct.pack("<I", int(self._flags(reading)))
        elif cid == Command.GET_GRASPING_STATE:
            data = struct.pack("<B", self.state.grasping_state)
        elif cid == Command.GET_OPENING_WIDTH:
            data = _FLOAT.pack(reading.width_mm)
        elif cid == Command.GET_FORCE:
            data = _FLOAT.pack(reading.force_n)
        else:  # GET_SPEED
            data = _FLOAT.pack(0.0)
        return [encode_reply(cid, Status.E_SUCCESS, data)]

    def _flags(self, reading) -> StateFlag:
        flags = StateFlag(0)
        for on, flag in (
            (self.state.referenced, StateFlag.SF_REFERENCED),
            (reading.moving, StateFlag.SF_MOVING),
            (reading.blocked, StateFlag.SF_BLOCKED_MINUS),
            (self.state.axis_stopped, StateFlag.SF_AXIS_STOPPED),
            (self.state.target_reached, StateFlag.SF_TARGET_POS_REACHED),
            (self.state.fast_stop, StateFlag.SF_FAST_STOP),
        ):
            if on:
                flags |= flag
        return flags

    def _constant(self, cid: int, payload: bytes) -> list[bytes]:
        data = {
            Command.GET_SYSTEM_INFO: self.info.pack,
            Command.GET_SYSTEM_LIMITS: self.limits.pack,
            Command.GET_FORCE_LIMIT: lambda: _FLOAT.pack(self.state.force_limit_n),
            Command.GET_ACCELERATION: lambda: _FLOAT.pack(self.state.accel_mm_s2),
            Command.GET_TEMPERATURE: lambda: struct.pack("<h", 310),  # 0.1 °C
        }.get(cid, lambda: b"")()
        return [encode_reply(cid, Status.E_SUCCESS, data)]

    def _loop(self, cid: int, payload: bytes) -> list[bytes]:
        return [encode_reply(cid, Status.E_SUCCESS, payload)]


_HANDLERS = {
    Command.LOOP: Wsg50Peer._loop,
    Command.DISCONNECT: Wsg50Peer._constant,
    Command.HOMING: Wsg50Peer._homing,
    Command.PREPOSITION: Wsg50Peer._preposition,
    Command.STOP: Wsg50Peer._stop,
    Command.FAST_STOP: Wsg50Peer._fast_stop,
    Command.ACK_FAST_STOP: Wsg50Peer._ack_fast_stop,
    Command.GRASP: Wsg50Peer._grasp,
    Command.RELEASE: Wsg50Peer._release,
    Command.SET_ACCELERATION: Wsg50Peer._set_acceleration,
    Command.GET_ACCELERATION: Wsg50Peer._constant,
    Command.SET_FORCE_LIMIT: Wsg50Peer._set_force_limit,
    Command.GET_FORCE_LIMIT: Wsg50Peer._constant,
    Command.TARE_FORCE: Wsg50Peer._constant,
    Command.GET_SYSTEM_STATE: Wsg50Peer._value,
    Command.GET_GRASPING_STATE: Wsg50Peer._value,
    Command.GET_OPENING_WIDTH: Wsg50Peer._value,
    Command.GET_SPEED: Wsg50Peer._value,
    Command.GET_FORCE: Wsg50Peer._value,
    Command.GET_TEMPERATURE: Wsg50Peer._constant,
    Command.GET_SYSTEM_INFO: Wsg50Peer._constant,
    Command.GET_SYSTEM_LIMITS: Wsg50Peer._constant,
}
# payload sizes the manual fixes (None: variable)
_PAYLOAD_SIZES = {
    Command.LOOP: None, Command.DISCONNECT: 0, Command.HOMING: 1, Command.PREPOSITION: 9, Command.STOP: 0,
    Command.FAST_STOP: 0, Command.ACK_FAST_STOP: 3, Command.GRASP: 8, Command.RELEASE: 8,
    Command.SET_ACCELERATION: 4, Command.GET_ACCELERATION: 0, Command.SET_FORCE_LIMIT: 4,
    Command.GET_FORCE_LIMIT: 0, Command.TARE_FORCE: 0, Command.GET_SYSTEM_STATE: QUERY_PAYLOAD,
    Command.GET_GRASPING_STATE: QUERY_PAYLOAD, Command.GET_OPENING_WIDTH: QUERY_PAYLOAD,
    Command.GET_SPEED: QUERY_PAYLOAD, Command.GET_FORCE: QUERY_PAYLOAD, Command.GET_TEMPERATURE: 0,
    Command.GET_SYSTEM_INFO: 0, Command.GET_SYSTEM_LIMITS: 0,
}


def _close(sock: socket.socket) -> None:
    try:
        sock.close()
    except OSError:
        pass


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="A WSG 50 gripper peer on loopback (binary command set over TCP).")
    parser.add_argument("--host", default="127.0.0.2")
    parser.add_argument("--port", type=int, default=DEFAULT_PORT)
    parser.add_argument("--object-width-mm", type=float, default=30.0,
                        help="width of the simulated object between the fingers (negative: none)")
    parser.add_argument("--unreferenced", action="store_true", help="start unreferenced: homing needed first")
    args = parser.parse_args(argv)
    finger = KinematicFinger(object_width_mm=args.object_width_mm if args.object_width_mm >= 0 else None)
    peer = Wsg50Peer(args.host, args.port, finger=finger, referenced=not args.unreferenced).start()
    serve_in_foreground(f"WSG 50 peer listening on {peer.host}:{peer.port}", peer.stop)


if __name__ == "__main__":
    main()
