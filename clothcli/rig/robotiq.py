"""Robotiq 2F-85 through Modbus with pymodbus (`driver: robotiq`): Modbus RTU on its serial line, or Modbus TCP.

Rig file fields: `transport` (rtu | tcp, default rtu), for rtu `serial` (e.g. /dev/ttyUSB0) and `baudrate`
(115200); for tcp `host` and `port` (502) - the 2F-85 itself speaks RTU, Modbus TCP reaches it through a
gateway or the Robotiq controller; `device_id` (9), `timeout_s` (0.5, per request), `retries` (1),
`activation_timeout_s` (10), `motion_timeout_s` (10), `move_force_n` (20, the force of plain moves),
and the calibration: `stroke_mm` (85), `position_open` (3), `position_closed` (230), `force_per_ma_n` (0.4).

The gripper reports motor current, not force: `force_n` in a reading is the current times `force_per_ma_n`,
an estimate to calibrate on the rig. It closes at 20-150 mm/s with 20-235 N: a slower closure or a lower force
is refused before anything is sent (the paper's 4 mm/s closure is not possible with this gripper).
connect() moves nothing; home() runs the activation (the fingers open and close fully to calibrate).

Status you can trust. The status registers may lag the command registers (a real gripper's take ~20 ms), so
a status read right after a command can still describe the previous one. The driver therefore waits for
evidence that a status belongs to the new command before it believes it: every goto first clears rGTO and
waits until the status shows gGTO = 0, then sets rGTO, and only a status with gGTO = 1 after that answers for
the new goto (gOBJ is valid only then, the manual says); an activation first waits for the reset to show
(gSTA = 0) before it asks again and waits for gSTA = 3.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.exceptions import ModbusException
from pymodbus.framer import FramerType

from clothcli.errors import DeviceError, SafetyError
from clothcli.rig import robotiq_protocol as rq
from clothcli.rig.params import DeviceParams
from clothcli.rig.protocols import DeviceInfo, GripperReading
from clothcli.rig.registry import register
from clothcli.rig.safety import GripperMotion

# pymodbus reports link trouble on its logger as well; the driver raises one DeviceError line instead, so its
# messages only show where the application configured logging (no lastResort printing to stderr).
logging.getLogger("pymodbus.logging").addHandler(logging.NullHandler())

FIELDS = ("transport", "host", "port", "serial", "baudrate", "device_id", "timeout_s", "retries",
          "activation_timeout_s", "motion_timeout_s", "move_force_n", "stroke_mm", "position_open",
          "position_closed", "force_per_ma_n", "poll_interval_s")
CLOSED_POSITION_REQUEST = 255  # a grasp asks for fully closed and stops on the object


class Robotiq2F85Gripper:
    def __init__(self, make_client: Callable[[], Any], where: str, device_id: int = rq.DEFAULT_DEVICE_ID,
                 calibration: rq.Calibration = rq.Calibration(), activation_timeout_s: float = 10.0,
                 motion_timeout_s: float = 10.0, move_force_n: float = 20.0, poll_interval_s: float = 0.01,
                 clock_s: Callable[[], float] = time.monotonic):
        self._make_client = make_client
        self.where, self.device_id, self.cal = where, device_id, calibration
        self.activation_timeout_s, self.motion_timeout_s = activation_timeout_s, motion_timeout_s
        self.move_force_n, self.poll_interval_s = move_force_n, poll_interval_s
        self.clock_s = clock_s
        self._client: Any = None
        self._request = rq.Request()
        self._lock = threading.RLock()

    # --- connection ------------------------------------------------------------------------------------------

    def connect(self) -> None:
        with self._lock:
            if self._client is not None:
                return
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
            try:
                self._request = rq.Request.from_registers(self._read(rq.OUTPUT_ADDRESS, "the command registers"))
                self._status()
            except DeviceError:
                self._close()
                raise

    def disconnect(self) -> None:
        with self._lock:
            self._close()

    def _close(self) -> None:
        client, self._client = self._client, None
        if client is not None:
            client.close()

    def __enter__(self) -> Robotiq2F85Gripper:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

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
        """rGTO 0: the fingers stop where they are."""
        with self._lock:
            self._write(rq.Request(rq.R_ACT, self._request.position, self._request.speed, self._request.force))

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
            raise DeviceError(f"{self.where}: the gripper is not activated; run home (activation) first")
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
            raise DeviceError(f"{self.where}: not connected")
        return self._client


def _first_line(exc: BaseException) -> str:
    return (str(exc).strip().splitlines() or [type(exc).__name__])[0]


@register("gripper", "robotiq")
def build_robotiq(spec, context) -> Robotiq2F85Gripper:
    params = DeviceParams(spec, context.config.path, allowed=FIELDS)
    transport = params.text("transport", "rtu")
    timeout_s = params.number("timeout_s", 0.5, positive=True)
    retries = params.integer("retries", 1, minimum=0)
    if transport == "tcp":
        host, port = params.text("host"), params.integer("port", 502, minimum=1)
        where = f"Robotiq 2F-85 at {host}:{port} (Modbus TCP)"

        def make_client() -> Any:
            return ModbusTcpClient(host, port=port, framer=FramerType.SOCKET, timeout=timeout_s, retries=retries,
                                   reconnect_delay=0)
    elif transport == "rtu":
        serial_path = params.text("serial")
        baudrate = params.integer("baudrate", rq.DEFAULT_BAUDRATE, minimum=1)
        where = f"Robotiq 2F-85 on {serial_path} (Modbus RTU)"

        def make_client() -> Any:
            return ModbusSerialClient(serial_path, framer=FramerType.RTU, baudrate=baudrate, bytesize=8, parity="N",
                                      stopbits=1, timeout=timeout_s, retries=retries, reconnect_delay=0)
    else:
        raise params.error("transport", f"expected rtu or tcp, got {transport!r}")
    device_id = params.integer("device_id", rq.DEFAULT_DEVICE_ID, minimum=1)
    if device_id > 247:
        raise params.error("device_id", f"a Modbus unit id is 1..247, got {device_id}")
    calibration = rq.Calibration(
        stroke_mm=params.number("stroke_mm", 85.0, positive=True),
        position_open=params.integer("position_open", 3, minimum=0),
        position_closed=params.integer("position_closed", 230, minimum=1),
        force_per_ma_n=params.number("force_per_ma_n", 0.4, positive=True),
    )
    if not calibration.position_open < calibration.position_closed <= 255:
        raise params.error("position_closed", "must lie above position_open and be at most 255")
    return Robotiq2F85Gripper(
        make_client, where, device_id=device_id, calibration=calibration,
        activation_timeout_s=params.number("activation_timeout_s", 10.0, positive=True),
        motion_timeout_s=params.number("motion_timeout_s", 10.0, positive=True),
        move_force_n=params.number("move_force_n", 20.0, positive=True),
        poll_interval_s=params.number("poll_interval_s", 0.01, positive=True),
        clock_s=context.clock_s,
    )
