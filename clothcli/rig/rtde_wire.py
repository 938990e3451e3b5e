"""RTDE's wire format (Universal Robots "Real-Time Data Exchange" guide, protocol version 2), both directions.

Shared by the ur_rtde driver's pre-flight handshake and the loopback controller peer, so that both sides
agree on the bytes by construction and the peer is checked against the real ur_rtde library in the tests.
Every packet: `u16 size (big-endian, includes this 3-byte header) | u8 type | payload`, numbers big-endian.
"""

from __future__ import annotations

import socket
import struct

RTDE_PORT = 30004
HEADER = struct.Struct(">HB")
PROTOCOL_VERSION = 2

REQUEST_PROTOCOL_VERSION = "V"
GET_URCONTROL_VERSION = "v"
TEXT_MESSAGE = "M"
DATA_PACKAGE = "U"
CONTROL_PACKAGE_SETUP_OUTPUTS = "O"
CONTROL_PACKAGE_SETUP_INPUTS = "I"
CONTROL_PACKAGE_START = "S"
CONTROL_PACKAGE_PAUSE = "P"

# struct format of each RTDE data type
TYPE_FORMATS = {
    "BOOL": "?", "UINT8": "B", "UINT32": "I", "UINT64": "Q", "INT32": "i", "DOUBLE": "d",
    "VECTOR3D": "3d", "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I",
}


def encode(packet_type: str, payload: bytes = b"") -> bytes:
    return HEADER.pack(HEADER.size + len(payload), ord(packet_type)) + payload


def encode_setup_outputs(frequency_hz: float, names: list[str]) -> bytes:
    return encode(CONTROL_PACKAGE_SETUP_OUTPUTS, struct.pack(">d", frequency_hz) + ",".join(names).encode())


def encode_text_message(message: str, source: str, warning_level: int) -> bytes:
    """Version-2 text message (warning levels: 0 exception, 1 error, 2 warning, 3 info)."""
    msg, src = message.encode()[:255], source.encode()[:255]
    return encode(TEXT_MESSAGE, bytes([len(msg)]) + msg + bytes([len(src)]) + src + bytes([warning_level]))


def encode_values(types: list[str], values: list) -> bytes:
    out = bytearray()
    for kind, value in zip(types, values, strict=True):
        fmt = ">" + TYPE_FORMATS[kind]
        out += struct.pack(fmt, *value) if isinstance(value, (list, tuple)) else struct.pack(fmt, value)
    return bytes(out)


def decode_values(types: list[str], payload: bytes) -> list:
    """A data package's values (after its recipe-id byte), in recipe order; vectors as lists."""
    values, offset = [], 0
    for kind in types:
        fmt = struct.Struct(">" + TYPE_FORMATS[kind])
        unpacked = fmt.unpack_from(payload, offset)
        offset += fmt.size
        values.append(list(unpacked) if len(unpacked) > 1 else unpacked[0])
    if offset != len(payload):
        raise ValueError(f"data package holds {len(payload)} bytes, the recipe {offset}")
    return values


def _recv_exact(sock: socket.socket, n: int) -> bytes:
    chunks, got = [], 0
    while got < n:
        chunk = sock.recv(n - got)
        if not chunk:
            raise ConnectionError("the peer closed the connection")
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def read_packet(sock: socket.socket) -> tuple[str, bytes]:
    """One packet (type letter, payload); the socket's own timeout bounds the wait (socket.timeout)."""
    size, type_byte = HEADER.unpack(_recv_exact(sock, HEADER.size))
    if size < HEADER.size:
        raise ConnectionError(f"malformed RTDE packet: size {size}")
    return chr(type_byte), _recv_exact(sock, size - HEADER.size)
