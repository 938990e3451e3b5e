"""The 2F-85 register map, byte for byte against the Modbus RTU examples in the Robotiq manual.

The frames are built by pymodbus' own RTU framer from our register values, so layout, unit id and CRC all
have to agree with the manual.
"""

import pytest
from pymodbus.framer import FramerRTU
from pymodbus.pdu import DecodePDU
from pymodbus.pdu.register_message import ReadHoldingRegistersRequest, WriteMultipleRegistersRequest

from clothcli.rig import robotiq_protocol as rq


def rtu_write(request: rq.Request) -> str:
    pdu = WriteMultipleRegistersRequest(dev_id=rq.DEFAULT_DEVICE_ID, address=rq.OUTPUT_ADDRESS,
                                        registers=request.registers())
    return FramerRTU(DecodePDU(False)).buildFrame(pdu).hex(" ").upper()


@pytest.mark.parametrize(("request_", "manual"), [
    (rq.Request(), "09 10 03 E8 00 03 06 00 00 00 00 00 00 73 30"),  # clear rACT
    (rq.Request(action=rq.R_ACT), "09 10 03 E8 00 03 06 01 00 00 00 00 00 72 E1"),  # activate
    (rq.Request(rq.R_ACT | rq.R_GTO, 255, 255, 255), "09 10 03 E8 00 03 06 09 00 00 FF FF FF 42 29"),  # close
])
def test_command_frames_match_the_manual(request_, manual):
    assert rtu_write(request_) == manual


def test_status_read_frame_matches_the_manual():
    pdu = ReadHoldingRegistersRequest(dev_id=9, address=rq.INPUT_ADDRESS, count=3)
    assert FramerRTU(DecodePDU(False)).buildFrame(pdu).hex(" ").upper() == "09 03 07 D0 00 03 04 0E"


def test_status_bytes():
    # the manual polls for status byte 0x31 after activation: gACT=1, gSTA=3 (activation completed)
    status = rq.GripperStatus.from_registers([0x3100, 0x0000, 0x0000])
    assert status.activated and status.activation == rq.STA_ACTIVE and status.object_state == 0
    # gripper stopped on an object while closing: gOBJ=2, gGTO, gACT, gSTA=3 -> 0xB9; fault 0x0E; echo 0xFF
    full = rq.GripperStatus(True, True, rq.STA_ACTIVE, rq.OBJ_CONTACT_CLOSING, 0x0E, 0, 0xFF, 0xBD, 0x1A)
    assert full.registers() == [0xB900, 0x0EFF, 0xBD1A]
    assert rq.GripperStatus.from_registers(full.registers()) == full
    assert rq.Request.from_registers(rq.Request(0x09, 10, 20, 30).registers()) == rq.Request(0x09, 10, 20, 30)


def test_calibration_maps_the_stroke_and_ranges():
    cal = rq.Calibration()
    assert cal.position_for(85.0) == 3 and cal.position_for(0.0) == 230
    assert cal.width_for(3) == 85.0 and cal.width_for(255) == 0.0
    assert cal.width_for(cal.position_for(42.0)) == pytest.approx(42.0, abs=0.4)
    assert (cal.speed_byte(20.0), cal.speed_byte(150.0), cal.force_byte(235.0)) == (0, 255, 255)
    assert cal.force_for(cal.force_byte(100.0)) == pytest.approx(100.0, abs=0.5)
    assert cal.force_from_current(cal.current_for(40.0)) == pytest.approx(40.0, abs=2.0)


def test_every_fault_has_a_message():
    assert "activation bit" in rq.describe_fault(0x07)
    assert "overcurrent" in rq.describe_fault(0x0E)
    assert rq.describe_fault(0x03) == "fault 0x03: unknown fault"
