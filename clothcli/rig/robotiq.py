"""Robotiq 2F-85 through Modbus with pymodbus (`driver: robotiq`; fields: RobotiqConfig): Modbus RTU on its
serial line, or Modbus TCP (the 2F-85 itself speaks RTU; TCP reaches it through a gateway or its controller).

The gripper reports motor current, not force: `force_n` in a reading is the current times `force_per_ma_n`,
an estimate to calibrate on the rig. It closes at 20-150 mm/s with 20-235 N: a slower closure or a lower force
is refused before anything is sent (the paper's 4 mm/s closure is not possible with this gripper).
connect() moves nothing; home() runs the activation (the fingers open and close fully to calibrate), which a
2F-85 needs before any motion: with `home_on_connect` (default) the safety gate runs it right after connecting
a gripper that is not activated.

Status you can trust. The status registers may lag the command registers (a real gripper's take ~20 ms), so
a status read right after a command can still describe the previous one. The driver therefore waits for
evidence that a status belongs to the new command before it believes it: every goto first clears rGTO and
waits until the status shows gGTO = 0, then sets rGTO, and only a status with gGTO = 1 after that answers for
the new goto (gOBJ is valid only then, the manual says); an activation first waits for the reset to show
(gSTA = 0) before it asks again and waits for gSTA = 3.
"""

from __future__ import annotations

import enum
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ModbusException
from pymodbus.framer import FramerType

from clothcli.errors import DeviceError, SafetyError
from clothcli.rig import robotiq_protocol as rq
from clothcli.rig.device import DeviceDriver
from clothcli.rig.driver_config import ConfigFieldError, setting
from clothcli.rig.protocols import DeviceInfo, GripperMotion, GripperReading
from clothcli.rig.registry import register

# pymodbus reports link trouble on its logger as well; the driver raises one DeviceError line instead, so its
# messages only show where the application configured logging (no lastResort printing to stderr).
logging.getLogger("pymodbus.logging").addHandler(logging.NullHandler())

CLOSED_POSITION_REQUEST = 255  # a grasp asks for fully closed and stops on the object


class Transport(enum.Enum):
    RTU = "rtu"
    TCP = "tcp"


@dataclass(frozen=True)
class RobotiqConfig:
    """Robotiq 2F-85 adaptive gripper, Modbus RTU on its RS-485 line or Modbus TCP through a gateway."""

    transport: Transport = setting(Transport.RTU, doc="rtu: the gripper's serial line; tcp: a Modbus TCP gateway")
    host: str | None = setting(None, doc="the gateway's address (transport tcp)", example="192.168.1.30")
    port: int = setting(502, doc="the gateway's TCP port (transport tcp)", minimum=1, maximum=65535)
    serial: str | None = setting(None, doc="the serial port (transport rtu)", example="/dev/ttyUSB0", shown=True)
    baudrate: int = setting(rq.DEFAULT_BAUDRATE, unit="bit/s", doc="serial line speed (8N1)", minimum=1)
    device_id: int = setting(rq.DEFAULT_DEVICE_ID, doc="Modbus unit id", minimum=1, maximum=247)
    timeout_s: float = setting(0.5, unit="s", doc="longest wait for one Modbus reply", positive=True)
    retries: int = setting(1, doc="Modbus retries of a request", minimum=0)
    activation_timeout_s: float = setting(10.0, unit="s", doc="longest wait for the activation (home)", positive=True)
    home_on_connect: bool = setting(True, doc="activate it after connecting if it is not, through the gate "
                                    "(fingers move)")
    motion_timeout_s: float = setting(10.0, unit="s", doc="longest wait for a move to end", positive=True)
    move_force_n: float = setting(20.0, unit="N", doc="force of plain moves and releases, 20-235 (<= "
                                  "limits.max_grip_force_n)", positive=True)
    stroke_mm: float = setting(rq.Calibration.stroke_mm, unit="mm", doc="opening at position_open", positive=True)
    position_open: int = setting(rq.Calibration.position_open, doc="position byte when fully open", minimum=0)
    position_closed: int = setting(rq.Calibration.position_closed, doc="position byte when the fingers touch",
                                   minimum=1)
    force_per_ma_n: float = setting(rq.Calibration.force_per_ma_n, unit="N/mA", doc="force from motor current: "
                                    "an estimate, calibrate it on the rig", positive=True)
    poll_interval_s: float = setting(0.01, unit="s", doc="status polling period while waiting", positive=True)

    def validate(self) -> None:
        if self.transport is Transport.TCP and self.host is None:
            raise ConfigFieldError("host", "missing (driver 'robotiq' needs it with transport tcp)")
        if self.transport is Transport.RTU and self.serial is None:
            raise ConfigFieldError("serial", "missing (driver 'robotiq' needs it with transport rtu)")
        if not self.position_open < self.position_closed <= 255:
            raise ConfigFieldError("position_closed", "must lie above position_open and be at most 255")

    @property
    def calibration(self) -> rq.Calibration:
        return rq.Calibration(stroke_mm=self.stroke_mm, position_open=self.position_open,
                              position_closed=self.position_closed, force_per_ma_n=self.force_per_ma_n)


class Robotiq2F85Gripper(DeviceDriver):
    link_attribute = "_client"

    def __init__(self, make_client: Callable[[], Any], where: str, config: RobotiqConfig | None = None, *,
                 clock_s: Callable[[], float] = time.monotonic, **fields):
        """`make_client` opens the Modbus client; `config`, or its fields by keyword (`activation_timeout_s=2`)."""
        super().__init__(config if config is not None else RobotiqConfig(**fields))
        self._make_client, self._where = make_client, where
        self.cal = self.config.calibration
        self.clock_s = clock_s
        self.homing_pending = False  # connected, not activated, home_on_connect: the gate activates it next
        self._client: Any = None
        self._request = rq.Request()

    @property
    def where(self) -> str:
        return self._where

    # --- connection ------------------------------------------------------------------------------------------

    def _open(self) -> None:
        client = self._make_client()
        try:
            connected, reason = client.connect(), "refused, timed out, or no such serial port"
        except (ModbusException, OSError) as exc:
            connected, reason = False, _first_line(exc)
        if not connected:
            client.close()
            raise DeviceError(f"{self.where}: cannot connect ({reason}); is the gripper powered and the "
                              "address right?")
        self._client = client
        self._request = rq.Request.from_registers(self._read(rq.OUTPUT_ADDRESS, "the command registers"))
        status = self._status()
        self.homing_pending = self.home_on_connect and status.activation != rq.STA_ACTIVE

    def _drop(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            client.close()

    def info(self) -> DeviceInfo:
        with self._lock:
            status = self._status(check_faults=False)
            return DeviceInfo(
                kind="gripper", driver="robotiq", model="Robotiq 2F-85",
                details={
                    "address": self.where, "unit": self.device_id, "stroke_mm": self.cal.stroke_mm,
                    "activated": status.activation == rq.STA_ACTIVE,
                    "width_mm": round(self.cal.width_for(status.position), 2),
                    "fault": rq.describe_fault(status.fault) if status.fault else "none",
                },
            )

    # --- the Gripper protocol ----------------------------------------------------------------------------------

    @property
    def homing_motion(self) -> GripperMotion:
        """What activation does, for the safety gate: the fingers open fully and close fully, at a speed the
        gripper chooses (the 2F-85's fastest, at worst); no force is commanded."""
        return GripperMotion(self.cal.stroke_mm, self.cal.max_speed_mm_s)

    def home(self) -> None:
        """Activate: rACT 0 then 1, and wait for gSTA = 3 (activation completed)."""
        with self._lock:
            self._write(rq.Request())
            self._wait(lambda s: s.activation == rq.STA_RESET and not s.activated, self.activation_timeout_s,
                       "the reset before the activation")
            self._write(rq.Request(action=rq.R_ACT))
            self._wait(lambda s: s.activation == rq.STA_ACTIVE, self.activation_timeout_s, "activation")
            self.homing_pending = False

    def move_to(self, width_mm: float, speed_mm_s: float) -> None:
        with self._lock:
            self._check(width_mm, speed_mm_s, self.move_force_n)
            self._goto_and_wait(self.cal.position_for(width_mm), speed_mm_s, self.move_force_n, width_mm)

    def start_grasp(self, speed_mm_s: float, force_limit_n: float) -> None:
        with self._lock:
            self._check(None, speed_mm_s, force_limit_n)
            self._goto(CLOSED_POSITION_REQUEST, speed_mm_s, force_limit_n)

    def read(self) -> GripperReading:
        with self._lock:
            status = self._status()
            time_s = self.clock_s()
            wants_motion = bool(self._request.action & rq.R_GTO)
            taken = self._taken(status)
            return GripperReading(
                width_mm=self.cal.width_for(status.position), force_n=self.cal.force_from_current(status.current),
                moving=wants_motion and (not taken or status.object_state == rq.OBJ_MOVING),
                blocked=taken and status.object_state in (rq.OBJ_CONTACT_CLOSING, rq.OBJ_CONTACT_OPENING),
                time_s=time_s,
            )

    def release(self, width_mm: float, speed_mm_s: float) -> None:
        self.move_to(width_mm, speed_mm_s)

    def stop(self) -> None:
        """rGTO 0: the fingers stop where they are. rACT stays as it is: setting it on a gripper that is not
        activated would start an activation, which moves the fingers."""
        with self._lock:
            action = self._request.action & rq.R_ACT
            self._write(rq.Request(action, self._request.position, self._request.speed, self._request.force))

    # --- internals -------------------------------------------------------------------------------------------------

    def _check(self, width_mm: float | None, speed_mm_s: float, force_n: float) -> None:
        cal = self.cal
        if width_mm is not None and not (math.isfinite(width_mm) and 0.0 <= width_mm <= cal.stroke_mm):
            raise SafetyError(f"refused gripper command: width {width_mm} mm outside the 2F-85's stroke "
                              f"[0, {cal.stroke_mm}] mm")
        if not (math.isfinite(speed_mm_s) and cal.min_speed_mm_s <= speed_mm_s <= cal.max_speed_mm_s):
            raise SafetyError(f"refused gripper command: speed {speed_mm_s} mm/s outside the 2F-85's range "
                              f"[{cal.min_speed_mm_s}, {cal.max_speed_mm_s}] mm/s")
        if not (math.isfinite(force_n) and cal.min_force_n <= force_n <= cal.max_force_n):
            raise SafetyError(f"refused gripper command: force {force_n} N outside the 2F-85's range "
                              f"[{cal.min_force_n}, {cal.max_force_n}] N")

    def _goto(self, position: int, speed_mm_s: float, force_n: float) -> None:
        status = self._status()
        if status.activation != rq.STA_ACTIVE:
            raise DeviceError(f"{self.where}: the gripper is not activated; run home (activation) first, or set "
                              "home_on_connect: true")
        request = rq.Request(rq.R_ACT | rq.R_GTO, position, self.cal.speed_byte(speed_mm_s),
                             self.cal.force_byte(force_n))
        # rGTO falls and rises for every goto: an unchanged request is acted on again, and the gGTO = 0 seen in
        # between proves that a later gGTO = 1 (with its gOBJ and position echo) is the new goto's status
        self._write(rq.Request(rq.R_ACT, position, request.speed, request.force))
        self._wait(lambda s: not s.going, self.motion_timeout_s, "the stop before the new goto")
        self._write(request)

    def _goto_and_wait(self, position: int, speed_mm_s: float, force_n: float, width_mm: float) -> None:
        self._goto(position, speed_mm_s, force_n)
        status = self._wait(lambda s: self._taken(s) and s.object_state != rq.OBJ_MOVING,
                            self.motion_timeout_s, f"the move to {width_mm:.1f} mm")
        if status.object_state != rq.OBJ_AT_POSITION:
            raise DeviceError(f"{self.where}: the move to {width_mm:.1f} mm stopped on an obstacle at "
                              f"{self.cal.width_for(status.position):.1f} mm")

    def _taken(self, status: rq.GripperStatus) -> bool:
        """The status is the current goto's: gGTO is set again (after the gGTO = 0 `_goto` waited for) and the
        position echo is ours."""
        return status.going and status.position_request == self._request.position

    def _wait(self, done: Callable[[rq.GripperStatus], bool], timeout_s: float, what: str) -> rq.GripperStatus:
        deadline = time.monotonic() + timeout_s
        while True:
            status = self._status()
            if done(status):
                return status
            if time.monotonic() >= deadline:
                raise DeviceError(f"{self.where}: {what} did not finish within {timeout_s:g} s")
            time.sleep(self.poll_interval_s)

    def _status(self, check_faults: bool = True) -> rq.GripperStatus:
        status = rq.GripperStatus.from_registers(self._read(rq.INPUT_ADDRESS, "the status registers"))
        if check_faults and status.fault and status.fault != 0x09:  # 0x09 clears as soon as we talk again
            raise DeviceError(f"{self.where}: the gripper reports {rq.describe_fault(status.fault)}")
        if check_faults and status.controller_fault:
            raise DeviceError(f"{self.where}: the controller reports fault 0x{status.controller_fault:X}")
        return status

    def _read(self, address: int, what: str) -> list[int]:
        client = self._need_client()
        try:
            result = client.read_holding_registers(address, count=rq.REGISTER_COUNT, device_id=self.device_id)
        except (ModbusException, OSError) as exc:
            raise DeviceError(f"{self.where}: no answer reading {what} ({_first_line(exc)})") from None
        if result.isError():
            raise DeviceError(f"{self.where}: the gripper refused reading {what} ({result})")
        return list(result.registers)

    def _write(self, request: rq.Request) -> None:
        client = self._need_client()
        try:
            result = client.write_registers(rq.OUTPUT_ADDRESS, request.registers(), device_id=self.device_id)
        except (ModbusException, OSError) as exc:
            raise DeviceError(f"{self.where}: no answer writing the command ({_first_line(exc)})") from None
        if result.isError():
            raise DeviceError(f"{self.where}: the gripper refused the command ({result})")
        self._request = request

    def _need_client(self) -> Any:
        if self._client is None:
            raise self.not_connected()
        return self._client


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


@register("gripper", "robotiq", RobotiqConfig)
def build_robotiq(config: RobotiqConfig, context) -> Robotiq2F85Gripper:
    if config.transport is Transport.TCP:
        where = f"Robotiq 2F-85 at {config.host}:{config.port} (Modbus TCP)"

        def make_client() -> Any:
            return ModbusTcpClient(config.host, port=config.port, framer=FramerType.SOCKET, timeout=config.timeout_s,
                                   retries=config.retries, reconnect_delay=0)
    else:
        where = f"Robotiq 2F-85 on {config.serial} (Modbus RTU)"

        def make_client() -> Any:
            return ModbusSerialClient(config.serial, framer=FramerType.RTU, baudrate=config.baudrate, bytesize=8,
                                      parity="N", stopbits=1, timeout=config.timeout_s, retries=config.retries,
                                      reconnect_delay=0)
    return Robotiq2F85Gripper(make_client, where, config, clock_s=context.clock_s)
