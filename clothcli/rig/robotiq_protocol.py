"""The Robotiq 2F-85's Modbus register map: the command and status bytes, fault codes, unit conversions.

Pure values and functions, shared by the driver (rig/robotiq.py) and the loopback server
(testing/peers/robotiq_server.py) so that both read the same bits.

Robot output / gripper input (written with FC16) from register 0x03E8, six bytes, high byte first:
  byte 0  ACTION REQUEST: bit 0 rACT (activate), bit 3 rGTO (go to), bit 4 rATR (automatic release),
          bit 5 rARD (auto-release direction: 1 = open)
  byte 1, 2 reserved; byte 3 rPR position request (0 = open, 255 = closed); byte 4 rSP speed; byte 5 rFR force
Robot input / gripper output (read with FC03 or FC04) from register 0x07D0:
  byte 0  GRIPPER STATUS: bit 0 gACT, bit 3 gGTO, bits 4-5 gSTA (activation), bits 6-7 gOBJ (object detection)
  byte 1 reserved; byte 2 FAULT STATUS (low nibble gFLT, high nibble kFLT of the controller);
  byte 3 gPR position request echo; byte 4 gPO position; byte 5 gCU motor current (x 10 mA)
The gripper answers as Modbus unit (device id) 9.
"""

from __future__ import annotations

from dataclasses import dataclass

OUTPUT_ADDRESS = 0x03E8
INPUT_ADDRESS = 0x07D0
REGISTER_COUNT = 3
DEFAULT_DEVICE_ID = 9
DEFAULT_BAUDRATE = 115200  # RTU: 115200 baud, 8 data bits, no parity, 1 stop bit

# ACTION REQUEST bits
R_ACT, R_GTO, R_ATR, R_ARD = 0x01, 0x08, 0x10, 0x20
# GRIPPER STATUS bits
G_ACT, G_GTO = 0x01, 0x08
STA_RESET, STA_ACTIVATING, STA_ACTIVE = 0, 1, 3  # gSTA (2 is not used)
OBJ_MOVING, OBJ_CONTACT_OPENING, OBJ_CONTACT_CLOSING, OBJ_AT_POSITION = 0, 1, 2, 3  # gOBJ
CURRENT_MA_PER_UNIT = 10.0

# gFLT, from the 2F-85 manual's fault table (0x00 is no fault)
FAULTS: dict[int, str] = {
    0x05: "action delayed: the (re)activation must complete before this action",
    0x07: "the activation bit must be set before this action",
    0x08: "maximum operating temperature exceeded (>= 85 °C); let it cool below 80 °C",
    0x09: "no communication for at least 1 second",
    0x0A: "under the minimum operating voltage",
    0x0B: "automatic release in progress",
    0x0C: "internal fault; contact Robotiq support",
    0x0D: "activation fault: check that nothing obstructs the fingers",
    0x0E: "overcurrent triggered",
    0x0F: "automatic release completed",
}
MINOR_FAULTS = frozenset({0x05, 0x07, 0x08, 0x09})  # cleared by the gripper itself or by the next right action


def describe_fault(code: int) -> str:
    return f"fault 0x{code:02X}: {FAULTS.get(code, 'unknown fault')}"


@dataclass(frozen=True)
class Request:
    """The three command registers."""

    action: int = 0
    position: int = 0
    speed: int = 0
    force: int = 0

    def registers(self) -> list[int]:
        return [self.action << 8, self.position & 0xFF, (self.speed << 8) | self.force]

    @classmethod
    def from_registers(cls, regs: list[int]) -> Request:
        return cls(action=(regs[0] >> 8) & 0xFF, position=regs[1] & 0xFF, speed=(regs[2] >> 8) & 0xFF,
                   force=regs[2] & 0xFF)


@dataclass(frozen=True)
class GripperStatus:
    """The three status registers, unpacked."""

    activated: bool = False  # gACT
    going: bool = False  # gGTO
    activation: int = STA_RESET  # gSTA
    object_state: int = OBJ_MOVING  # gOBJ
    fault: int = 0  # gFLT
    controller_fault: int = 0  # kFLT
    position_request: int = 0  # gPR
    position: int = 0  # gPO
    current: int = 0  # gCU, x 10 mA

    def registers(self) -> list[int]:
        status = (G_ACT if self.activated else 0) | (G_GTO if self.going else 0)
        status |= (self.activation & 0x3) << 4 | (self.object_state & 0x3) << 6
        fault = (self.fault & 0xF) | (self.controller_fault & 0xF) << 4
        return [status << 8, (fault << 8) | self.position_request, (self.position << 8) | self.current]

    @classmethod
    def from_registers(cls, regs: list[int]) -> GripperStatus:
        status, fault = (regs[0] >> 8) & 0xFF, (regs[1] >> 8) & 0xFF
        return cls(
            activated=bool(status & G_ACT), going=bool(status & G_GTO), activation=(status >> 4) & 0x3,
            object_state=(status >> 6) & 0x3, fault=fault & 0xF, controller_fault=(fault >> 4) & 0xF,
            position_request=regs[1] & 0xFF, position=(regs[2] >> 8) & 0xFF, current=regs[2] & 0xFF,
        )


@dataclass(frozen=True)
class Calibration:
    """How the 2F-85's byte values map to millimetres, mm/s and newtons (data sheet ranges).

    Position: linear between `position_open` (fully open, `stroke_mm`) and `position_closed` (fingers touch);
    the defaults are the usual 2F-85 values. Force is not measured by the gripper: `force_per_ma_n` turns the
    motor current into an estimate, to be calibrated on the rig against a force gauge.
    """

    stroke_mm: float = 85.0
    position_open: int = 3
    position_closed: int = 230
    min_speed_mm_s: float = 20.0
    max_speed_mm_s: float = 150.0
    min_force_n: float = 20.0
    max_force_n: float = 235.0
    force_per_ma_n: float = 0.4

    def position_for(self, width_mm: float) -> int:
        span = self.position_closed - self.position_open
        value = self.position_closed - width_mm / self.stroke_mm * span
        return int(min(255, max(0, round(value))))

    def width_for(self, position: int) -> float:
        span = self.position_closed - self.position_open
        width = (self.position_closed - position) / span * self.stroke_mm
        return min(self.stroke_mm, max(0.0, width))

    def speed_byte(self, speed_mm_s: float) -> int:
        return _to_byte(speed_mm_s, self.min_speed_mm_s, self.max_speed_mm_s)

    def speed_for(self, value: int) -> float:
        return self.min_speed_mm_s + (self.max_speed_mm_s - self.min_speed_mm_s) * value / 255.0

    def force_byte(self, force_n: float) -> int:
        return _to_byte(force_n, self.min_force_n, self.max_force_n)

    def force_for(self, value: int) -> float:
        return self.min_force_n + (self.max_force_n - self.min_force_n) * value / 255.0

    def force_from_current(self, current: int) -> float:
        return current * CURRENT_MA_PER_UNIT * self.force_per_ma_n

    def current_for(self, force_n: float) -> int:
        return int(min(255, max(0, round(force_n / self.force_per_ma_n / CURRENT_MA_PER_UNIT))))


def _to_byte(value: float, lo: float, hi: float) -> int:
    return int(min(255, max(0, round((value - lo) / (hi - lo) * 255.0))))
