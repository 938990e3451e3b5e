"""The WSG 50 binary command set: frame encoding and decoding, the checksum, status codes and state flags.

Pure functions and values only, so the driver (rig/wsg50.py) and the loopback peer (testing/peers/wsg50_peer.py)
speak exactly the same bytes and neither can drift from the other.

Frame (both directions): ``AA AA AA | command id u8 | payload length u16 LE | payload | CRC-16 u16 LE``.
A reply's payload starts with a u16 LE status code, then the command's data; floats are IEEE 754 single,
little-endian. The CRC runs over preamble, header and payload with the table of polynomial 0x1021 and the
start value 0xFFFF, updated as ``crc = T[(crc ^ byte) & 0xFF] ^ (crc >> 8)`` - the manual's own update,
which is not the textbook (MSB-first) CCITT one.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag

PREAMBLE = b"\xaa\xaa\xaa"
HEADER_SIZE = len(PREAMBLE) + 1 + 2  # preamble, command id, payload length
CRC_SIZE = 2
MAX_PAYLOAD = 4096  # no command of the set comes near this; a larger length means the stream is garbled


def _crc_table() -> tuple[int, ...]:
    table = []
    for index in range(256):
        crc = index << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


CRC_TABLE = _crc_table()


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    for byte in data:
        crc = CRC_TABLE[(crc ^ byte) & 0xFF] ^ (crc >> 8)
    return crc


class Command(IntEnum):
    LOOP = 0x06
    DISCONNECT = 0x07  # disconnect announcement: without it the gripper goes into FAST STOP when the link drops
    HOMING = 0x20
    PREPOSITION = 0x21
    STOP = 0x22
    FAST_STOP = 0x23
    ACK_FAST_STOP = 0x24
    GRASP = 0x25
    RELEASE = 0x26
    SET_ACCELERATION = 0x30
    GET_ACCELERATION = 0x31
    SET_FORCE_LIMIT = 0x32
    GET_FORCE_LIMIT = 0x33
    TARE_FORCE = 0x38
    GET_SYSTEM_STATE = 0x40
    GET_GRASPING_STATE = 0x41
    GET_OPENING_WIDTH = 0x43
    GET_SPEED = 0x44
    GET_FORCE = 0x45
    GET_TEMPERATURE = 0x46
    GET_SYSTEM_INFO = 0x50
    GET_SYSTEM_LIMITS = 0x53


# Motion commands answer E_CMD_PENDING at once and send their final status when the motion ends.
MOTION_COMMANDS = frozenset({Command.HOMING, Command.PREPOSITION, Command.GRASP, Command.RELEASE})


class Status(IntEnum):
    E_SUCCESS = 0
    E_NOT_AVAILABLE = 1
    E_NO_SENSOR = 2
    E_NOT_INITIALIZED = 3
    E_ALREADY_RUNNING = 4
    E_FEATURE_NOT_SUPPORTED = 5
    E_INCONSISTENT_DATA = 6
    E_TIMEOUT = 7
    E_READ_ERROR = 8
    E_WRITE_ERROR = 9
    E_INSUFFICIENT_RESOURCES = 10
    E_CHECKSUM_ERROR = 11
    E_NO_PARAM_EXPECTED = 12
    E_NOT_ENOUGH_PARAMS = 13
    E_CMD_UNKNOWN = 14
    E_CMD_FORMAT_ERROR = 15
    E_ACCESS_DENIED = 16
    E_ALREADY_OPEN = 17
    E_CMD_FAILED = 18
    E_CMD_ABORTED = 19
    E_INVALID_HANDLE = 20
    E_NOT_FOUND = 21
    E_NOT_OPEN = 22
    E_IO_ERROR = 23
    E_INVALID_PARAMETER = 24
    E_INDEX_OUT_OF_BOUNDS = 25
    E_CMD_PENDING = 26
    E_OVERRUN = 27
    E_RANGE_ERROR = 28
    E_AXIS_BLOCKED = 29
    E_FILE_EXISTS = 30


# What each status means for someone standing at the rig (the DeviceError text).
STATUS_MEANING: dict[int, str] = {
    Status.E_SUCCESS: "success",
    Status.E_NOT_AVAILABLE: "the function or data is not available",
    Status.E_NO_SENSOR: "no sensor connected",
    Status.E_NOT_INITIALIZED: "the gripper is not referenced: run homing first",
    Status.E_ALREADY_RUNNING: "another motion is still running",
    Status.E_FEATURE_NOT_SUPPORTED: "feature not supported by this gripper",
    Status.E_INCONSISTENT_DATA: "inconsistent parameters",
    Status.E_TIMEOUT: "the gripper timed out",
    Status.E_READ_ERROR: "read error inside the gripper",
    Status.E_WRITE_ERROR: "write error inside the gripper",
    Status.E_INSUFFICIENT_RESOURCES: "the gripper is out of memory",
    Status.E_CHECKSUM_ERROR: "the gripper saw a bad checksum (noisy link?)",
    Status.E_NO_PARAM_EXPECTED: "the command takes no parameters",
    Status.E_NOT_ENOUGH_PARAMS: "not enough parameters",
    Status.E_CMD_UNKNOWN: "unknown command (firmware too old?)",
    Status.E_CMD_FORMAT_ERROR: "malformed command",
    Status.E_ACCESS_DENIED: "access denied: the gripper is in FAST STOP or another interface holds it",
    Status.E_ALREADY_OPEN: "the interface is already open",
    Status.E_CMD_FAILED: "the command failed",
    Status.E_CMD_ABORTED: "the motion was aborted (stop or fast stop)",
    Status.E_INVALID_HANDLE: "invalid handle",
    Status.E_NOT_FOUND: "not found",
    Status.E_NOT_OPEN: "not open",
    Status.E_IO_ERROR: "I/O error inside the gripper",
    Status.E_INVALID_PARAMETER: "invalid parameter",
    Status.E_INDEX_OUT_OF_BOUNDS: "index out of bounds",
    Status.E_CMD_PENDING: "command pending",
    Status.E_OVERRUN: "data overrun: the gripper cannot keep up",
    Status.E_RANGE_ERROR: "a parameter is outside the gripper's range",
    Status.E_AXIS_BLOCKED: "the fingers are blocked",
    Status.E_FILE_EXISTS: "file exists",
}


def describe_status(code: int) -> str:
    try:
        name = Status(code).name
    except ValueError:
        return f"unknown status {code}"
    return f"{name} ({STATUS_MEANING[code]})"


class StateFlag(IntFlag):
    """System state flags (Get System State, 0x40), as the manual numbers their bits."""

    SF_REFERENCED = 1 << 0
    SF_MOVING = 1 << 1
    SF_BLOCKED_MINUS = 1 << 2
    SF_BLOCKED_PLUS = 1 << 3
    SF_SOFT_LIMIT_MINUS = 1 << 4
    SF_SOFT_LIMIT_PLUS = 1 << 5
    SF_AXIS_STOPPED = 1 << 6
    SF_TARGET_POS_REACHED = 1 << 7
    SF_OVERDRIVE_MODE = 1 << 8
    SF_FORCECNTL_MODE = 1 << 9
    SF_FAST_STOP = 1 << 12
    SF_TEMP_WARNING = 1 << 13
    SF_TEMP_FAULT = 1 << 14
    SF_POWER_FAULT = 1 << 15
    SF_CURR_FAULT = 1 << 16
    SF_FINGER_FAULT = 1 << 17
    SF_CMD_FAILURE = 1 << 18
    SF_SCRIPT_RUNNING = 1 << 19
    SF_SCRIPT_FAILURE = 1 << 20


FAULT_FLAGS = {
    StateFlag.SF_FAST_STOP: "FAST STOP",
    StateFlag.SF_TEMP_FAULT: "temperature fault",
    StateFlag.SF_POWER_FAULT: "power fault",
    StateFlag.SF_CURR_FAULT: "motor current fault",
    StateFlag.SF_FINGER_FAULT: "finger fault",
}


class HomingDirection(IntEnum):
    DEFAULT = 0  # the direction set in the gripper's configuration
    POSITIVE = 1  # outwards
    NEGATIVE = 2  # inwards


@dataclass(frozen=True)
class Frame:
    """One decoded frame: for a request the payload is the parameters; for a reply see `Reply`.

    `crc_ok` False: the checksum did not match (or the length was impossible); the payload cannot be trusted.
    """

    command_id: int
    payload: bytes
    crc_ok: bool = True


@dataclass(frozen=True)
class Reply:
    command_id: int
    status: int
    data: bytes

    @property
    def pending(self) -> bool:
        return self.status == Status.E_CMD_PENDING


class FrameError(ValueError):
    """A reply's payload is too short for what its command returns."""


def encode(command_id: int, payload: bytes = b"") -> bytes:
    if not 0 <= command_id <= 0xFF:
        raise ValueError(f"command id {command_id} is not a byte")
    if len(payload) > 0xFFFF:
        raise ValueError(f"payload of {len(payload)} bytes does not fit the u16 length")
    body = PREAMBLE + struct.pack("<BH", command_id, len(payload)) + payload
    return body + struct.pack("<H", crc16(body))


def encode_reply(command_id: int, status: int, data: bytes = b"") -> bytes:
    return encode(command_id, struct.pack("<H", status) + data)


def parse_reply(frame: Frame) -> Reply:
    if len(frame.payload) < 2:
        raise FrameError(f"reply to command 0x{frame.command_id:02X} has no status code")
    (status,) = struct.unpack_from("<H", frame.payload)
    return Reply(frame.command_id, status, frame.payload[2:])


class FrameDecoder:
    """Turns a TCP byte stream into frames. Feed it bytes as they arrive; it keeps partial frames.

    Bytes before a preamble are skipped (a reconnect can start mid-frame); a frame whose checksum does not
    match comes out with crc_ok False, so the reader can answer or report it and decoding goes on.
    """

    def __init__(self) -> None:
        self._buffer = bytearray()

    def feed(self, data: bytes) -> list[Frame]:
        self._buffer += data
        frames = []
        while True:
            frame = self._next()
            if frame is None:
                return frames
            frames.append(frame)

    def _next(self) -> Frame | None:
        start = self._buffer.find(PREAMBLE)
        if start < 0:
            del self._buffer[: max(0, len(self._buffer) - (len(PREAMBLE) - 1))]
            return None
        del self._buffer[:start]
        # a run of more than three 0xAA: the frame starts at the last three
        while len(self._buffer) > len(PREAMBLE) and self._buffer[len(PREAMBLE)] == 0xAA:
            del self._buffer[0]
        if len(self._buffer) < HEADER_SIZE:
            return None
        command_id, length = struct.unpack_from("<BH", self._buffer, len(PREAMBLE))
        if length > MAX_PAYLOAD:
            del self._buffer[: len(PREAMBLE)]
            return Frame(command_id, b"", crc_ok=False)
        end = HEADER_SIZE + length + CRC_SIZE
        if len(self._buffer) < end:
            return None
        body = bytes(self._buffer[: HEADER_SIZE + length])
        (received_crc,) = struct.unpack_from("<H", self._buffer, HEADER_SIZE + length)
        del self._buffer[:end]
        return Frame(command_id, body[HEADER_SIZE:], crc_ok=crc16(body) == received_crc)


# --- payloads of the commands clothcli sends (and the peer parses) ---------------------------------------

PREPOSITION_RELATIVE = 0x01  # flags bit 0: relative motion
PREPOSITION_STOP_ON_BLOCK = 0x02  # flags bit 1: stop when blocked (else clamp)
AUTO_UPDATE = 0x01  # value queries, flags bit 0: periodic auto update
UPDATE_ON_CHANGE = 0x02  # value queries, flags bit 1: only when the value changed
FAST_STOP_ACK_KEY = b"ack"


def homing(direction: int = HomingDirection.DEFAULT) -> bytes:
    return encode(Command.HOMING, struct.pack("<B", direction))


def preposition(width_mm: float, speed_mm_s: float, stop_on_block: bool = True, relative: bool = False) -> bytes:
    flags = (PREPOSITION_STOP_ON_BLOCK if stop_on_block else 0) | (PREPOSITION_RELATIVE if relative else 0)
    return encode(Command.PREPOSITION, struct.pack("<Bff", flags, width_mm, speed_mm_s))


def grasp(part_width_mm: float, speed_mm_s: float) -> bytes:
    return encode(Command.GRASP, struct.pack("<ff", part_width_mm, speed_mm_s))


def release(open_width_mm: float, speed_mm_s: float) -> bytes:
    return encode(Command.RELEASE, struct.pack("<ff", open_width_mm, speed_mm_s))


def set_force_limit(force_n: float) -> bytes:
    return encode(Command.SET_FORCE_LIMIT, struct.pack("<f", force_n))


def query(command_id: int, auto_update: bool = False, on_change: bool = False, period_ms: int = 0) -> bytes:
    """A value query (system state, grasping state, width, speed, force): flags u8 and period u16 ms."""
    flags = (AUTO_UPDATE if auto_update else 0) | (UPDATE_ON_CHANGE if on_change else 0)
    return encode(command_id, struct.pack("<BH", flags, period_ms))


def simple(command_id: int) -> bytes:
    """A command without parameters (stop, fast stop, disconnect, system info, system limits)."""
    return encode(command_id)


def ack_fast_stop() -> bytes:
    return encode(Command.ACK_FAST_STOP, FAST_STOP_ACK_KEY)


# --- reply data --------------------------------------------------------------------------------------------


def unpack_float(data: bytes, what: str) -> float:
    if len(data) < 4:
        raise FrameError(f"{what}: reply carries {len(data)} bytes, expected a 4-byte float")
    return struct.unpack_from("<f", data)[0]


def unpack_state(data: bytes) -> StateFlag:
    if len(data) < 4:
        raise FrameError(f"system state: reply carries {len(data)} bytes, expected 4")
    return StateFlag(struct.unpack_from("<I", data)[0])


@dataclass(frozen=True)
class SystemInfo:
    device_type: int
    hardware_revision: int
    firmware_version: int  # u16, nibbles major.minor.patch.build
    serial_number: int

    @property
    def firmware(self) -> str:
        v = self.firmware_version
        return f"{v >> 12}.{(v >> 8) & 0xF}.{(v >> 4) & 0xF}"

    def pack(self) -> bytes:
        return struct.pack("<BBHI", self.device_type, self.hardware_revision, self.firmware_version, self.serial_number)

    @classmethod
    def unpack(cls, data: bytes) -> SystemInfo:
        if len(data) < 8:
            raise FrameError(f"system information: reply carries {len(data)} bytes, expected 8")
        return cls(*struct.unpack_from("<BBHI", data))


@dataclass(frozen=True)
class SystemLimits:
    """The gripper's own ranges (Get System Limits, 0x53); commands outside them are refused before sending."""

    stroke_mm: float
    min_speed_mm_s: float
    max_speed_mm_s: float
    min_accel_mm_s2: float
    max_accel_mm_s2: float
    min_force_n: float
    nominal_force_n: float
    overdrive_force_n: float

    def pack(self) -> bytes:
        return struct.pack("<8f", *(getattr(self, name) for name in self.__dataclass_fields__))

    @classmethod
    def unpack(cls, data: bytes) -> SystemLimits:
        if len(data) < 32:
            raise FrameError(f"system limits: reply carries {len(data)} bytes, expected 32")
        return cls(*struct.unpack_from("<8f", data))


# The WSG 50's data sheet values (the peer's defaults).
WSG50_LIMITS = SystemLimits(
    stroke_mm=110.0, min_speed_mm_s=5.0, max_speed_mm_s=420.0, min_accel_mm_s2=100.0, max_accel_mm_s2=5000.0,
    min_force_n=5.0, nominal_force_n=80.0, overdrive_force_n=80.0,
)
