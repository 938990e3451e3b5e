"""The WSG 50 frame encoder/decoder and checksum, byte for byte against frames worked out from the manual."""

import struct

import pytest

from clothcli.rig import wsg50_protocol as wsg
from clothcli.rig.wsg50_protocol import Command, StateFlag, Status


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# Frames given in the issue (from the command set reference manual) and published by other WSG 50 drivers.
@pytest.mark.parametrize(("frame", "expected"), [
    (wsg.homing(), "AA AA AA 20 01 00 00 8F 83"),  # homing, default direction
    (wsg.simple(Command.STOP), "AA AA AA 22 00 00 0E 76"),
    (wsg.query(Command.GET_OPENING_WIDTH), "AA AA AA 43 03 00 00 00 00 B8 10"),  # auto update off
    (wsg.simple(Command.DISCONNECT), "AA AA AA 07 00 00 35 4C"),  # disconnect announcement
    (wsg.ack_fast_stop(), "AA AA AA 24 03 00 61 63 6B DC B9"),  # "ack"
])
def test_known_frames_byte_exact(frame, expected):
    assert frame == h(expected)


def test_checksum_is_the_manuals_update_not_textbook_ccitt():
    # another driver's system-state query with auto update on: flags 01, period 0x3E08, CRC 43 4C
    assert wsg.crc16(h("AA AA AA 40 03 00 01 08 3E")) == 0x4C43
    # the textbook MSB-first CRC-CCITT(0xFFFF) of the homing frame differs: the update order matters
    crc = 0xFFFF
    for byte in h("AA AA AA 20 01 00 00"):
        crc = ((crc << 8) & 0xFFFF) ^ wsg.CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]
    assert crc != 0x838F
    assert wsg.crc16(h("AA AA AA 20 01 00 00")) == 0x838F


def test_table_is_polynomial_0x1021():
    assert wsg.CRC_TABLE[1] == 0x1021
    assert wsg.CRC_TABLE[:4] == (0x0000, 0x1021, 0x2042, 0x3063)
    assert wsg.CRC_TABLE[255] == 0x1EF0


def test_motion_payloads_little_endian_floats():
    # pre-position to 60 mm at 100 mm/s, stop on block (flags bit 1), absolute
    frame = wsg.preposition(60.0, 100.0, stop_on_block=True)
    assert frame[:15] == h("AA AA AA 21 09 00 02 00 00 70 42 00 00 C8 42")
    assert frame[15:] == struct.pack("<H", wsg.crc16(frame[:15]))
    assert wsg.preposition(10.0, 50.0, stop_on_block=False, relative=True)[6] == 0x01
    assert wsg.grasp(0.0, 5.0)[:14] == h("AA AA AA 25 08 00 00 00 00 00 00 00 A0 40")
    assert wsg.release(60.0, 100.0)[:14] == h("AA AA AA 26 08 00 00 00 70 42 00 00 C8 42")
    assert wsg.set_force_limit(20.0)[:10] == h("AA AA AA 32 04 00 00 00 A0 41")
    assert wsg.homing(wsg.HomingDirection.NEGATIVE)[6] == 0x02


def test_decoder_reassembles_split_frames_and_skips_garbage():
    width_reply = wsg.encode_reply(Command.GET_OPENING_WIDTH, Status.E_SUCCESS, struct.pack("<f", 42.5))
    pending = wsg.encode_reply(Command.GRASP, Status.E_CMD_PENDING)
    stream = b"\x00\x13\xaa" + width_reply + pending
    decoder = wsg.FrameDecoder()
    frames = []
    for i in range(0, len(stream), 3):
        frames += decoder.feed(stream[i:i + 3])
    replies = [wsg.parse_reply(f) for f in frames]
    assert [(r.command_id, r.status) for r in replies] == [(0x43, 0), (0x25, 26)]
    assert wsg.unpack_float(replies[0].data, "width") == 42.5
    assert replies[1].pending


def test_decoder_marks_a_bad_checksum_and_goes_on():
    good = wsg.encode_reply(Command.GET_FORCE, Status.E_SUCCESS, struct.pack("<f", 3.0))
    bad = bytearray(wsg.encode_reply(Command.GET_OPENING_WIDTH, Status.E_SUCCESS, struct.pack("<f", 1.0)))
    bad[-1] ^= 0xFF
    frames = wsg.FrameDecoder().feed(bytes(bad) + good)
    assert [(f.command_id, f.crc_ok) for f in frames] == [(0x43, False), (0x45, True)]


def test_reply_data_too_short_is_a_frame_error():
    with pytest.raises(wsg.FrameError, match="4-byte float"):
        wsg.unpack_float(b"\x00\x01", "width")
    with pytest.raises(wsg.FrameError, match="no status"):
        wsg.parse_reply(wsg.Frame(0x43, b"\x00"))


def test_status_codes_and_flags_as_in_the_manual():
    assert (Status.E_CMD_PENDING, Status.E_AXIS_BLOCKED, Status.E_RANGE_ERROR) == (26, 29, 28)
    assert (Status.E_ACCESS_DENIED, Status.E_CMD_FAILED, Status.E_CHECKSUM_ERROR) == (16, 18, 11)
    assert "not referenced" in wsg.describe_status(Status.E_NOT_INITIALIZED)
    assert wsg.describe_status(99) == "unknown status 99"
    assert all(code in wsg.STATUS_MEANING for code in Status)
    assert StateFlag.SF_FAST_STOP == 1 << 12 and StateFlag.SF_MOVING == 1 << 1


def test_system_info_and_limits_round_trip():
    info = wsg.SystemInfo(1, 2, 0x4020, 123)
    assert wsg.SystemInfo.unpack(info.pack()) == info and info.firmware == "4.0.2"
    assert wsg.SystemLimits.unpack(wsg.WSG50_LIMITS.pack()) == wsg.WSG50_LIMITS
