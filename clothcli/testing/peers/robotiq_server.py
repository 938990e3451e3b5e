"""A Robotiq 2F-85 on loopback: a pymodbus server (Modbus TCP, or RTU on a serial line) holding the gripper's
register map and moving a simulated finger.

Writes to the command registers (0x03E8..) drive a small state machine as the 2F-85 manual describes it:
rACT 0 → reset; rACT 0→1 → activation (gSTA 1, then 3 after `activation_s`); rGTO with a new position, speed
or force → a motion of the KinematicFinger (speed and force converted from their bytes); rGTO 0 → stop;
rATR → automatic release (fault 0x0B, then 0x0F). A goto without activation sets fault 0x07, during activation
0x05. Reads of the status registers (0x07D0..) are computed from the finger at that moment: gPO from its
width, gOBJ from whether it moves or stopped on the object while closing (2) or opening (1), gCU from its force.
`inject_fault(code)` sets gFLT as a real fault would; `silent=True` makes the server drop every request.
`status_lag_s` (e.g. 0.02) makes the gripper act on each command that long after it was written, so its
status registers lag the commands as a real 2F-85's may: a read right after a write still shows the old
command's gGTO, gSTA, gOBJ and position echo.

Run it by hand: `python -m clothcli.testing.peers.robotiq_server --host 127.0.0.3 --port 5020`.
"""

from __future__ import annotations

import argparse
import asyncio
import threading
import time

from pymodbus.constants import ExcCodes
from pymodbus.framer import FramerType
from pymodbus.server import ModbusSerialServer, ModbusTcpServer
from pymodbus.simulator import DataType, SimData, SimDevice

from clothcli.rig import robotiq_protocol as rq
from clothcli.testing.peers.finger import KinematicFinger
from clothcli.testing.peers.foreground import serve_in_foreground


class Robotiq2F85Model:
    """The gripper's state machine over a KinematicFinger; all methods run on the server's event loop."""

    def __init__(self, calibration: rq.Calibration = rq.Calibration(), object_width_mm: float | None = 30.0,
                 stiffness_n_per_mm: float = 4.0, activation_s: float = 0.05, status_lag_s: float = 0.0):
        self.cal = calibration
        self.finger = KinematicFinger(width_mm=calibration.stroke_mm, object_width_mm=object_width_mm,
                                      stiffness_n_per_mm=stiffness_n_per_mm)
        self.activation_s = activation_s
        self.request = rq.Request()
        self.activation = rq.STA_RESET
        self.activation_done_s = 0.0
        self.fault = 0
        self.auto_release = False
        self.closing = False
        self.status_lag_s = status_lag_s
        self._queued: list[tuple[float, rq.Request]] = []  # (when it takes effect, command) with a lag
        self.lock = threading.Lock()

    def write(self, new: rq.Request) -> None:
        with self.lock:
            if self.status_lag_s > 0:
                self._queued.append((time.monotonic() + self.status_lag_s, new))
                return
            self._apply(new)

    def _take_due(self, now: float) -> None:
        """Act on the commands whose lag has passed, in the order they were written."""
        while self._queued and self._queued[0][0] <= now:
            self._apply(self._queued.pop(0)[1])

    def _apply(self, new: rq.Request) -> None:
        old, self.request = self.request, new
        now = time.monotonic()
        if not new.action & rq.R_ACT:
            self.activation, self.fault, self.auto_release = rq.STA_RESET, 0, False
            self.finger.halt()
            return
        if not old.action & rq.R_ACT or self.activation == rq.STA_RESET:
            self.activation, self.activation_done_s, self.fault = rq.STA_ACTIVATING, now + self.activation_s, 0
            self.finger.position(self.cal.stroke_mm, self.cal.max_speed_mm_s, self.cal.max_force_n)
        if new.action & rq.R_ATR:
            self.auto_release, self.fault = True, 0x0B
            target = self.cal.stroke_mm if new.action & rq.R_ARD else 0.0
            self.finger.position(target, self.cal.min_speed_mm_s, self.cal.min_force_n)
            return
        if not new.action & rq.R_GTO:
            self.finger.halt()
            return
        self._refresh(now)
        if self.activation != rq.STA_ACTIVE:
            self.fault = 0x05
            return
        if not old.action & rq.R_GTO or (new.position, new.speed, new.force) != (old.position, old.speed,
                                                                                 old.force):
            self.fault = 0
            self._goto(new)

    def _goto(self, req: rq.Request) -> None:
        target = self.cal.width_for(req.position)
        self.closing = target < self.finger.sample().width_mm
        self.finger.position(target, self.cal.speed_for(req.speed), self.cal.force_for(req.force))

    def _refresh(self, now: float) -> None:
        if self.activation == rq.STA_ACTIVATING and now >= self.activation_done_s:
            self.activation = rq.STA_ACTIVE
            if self.request.action & rq.R_GTO:
                self._goto(self.request)
        if self.auto_release and not self.finger.sample().moving:
            self.fault = 0x0F

    def status(self) -> rq.GripperStatus:
        with self.lock:
            self._take_due(time.monotonic())
            self._refresh(time.monotonic())
            reading = self.finger.sample()
            req = self.request
            active = self.activation == rq.STA_ACTIVE
            going = bool(req.action & rq.R_GTO) and active
            if not going or reading.moving:
                obj = rq.OBJ_MOVING
            elif reading.blocked:
                obj = rq.OBJ_CONTACT_CLOSING if self.closing else rq.OBJ_CONTACT_OPENING
            else:
                obj = rq.OBJ_AT_POSITION
            fault = self.fault
            if fault == 0 and req.action & rq.R_GTO and not req.action & rq.R_ACT:
                fault = 0x07
            return rq.GripperStatus(
                activated=bool(req.action & rq.R_ACT), going=going, activation=self.activation, object_state=obj,
                fault=fault, position_request=req.position, position=self.cal.position_for(reading.width_mm),
                current=self.cal.current_for(reading.force_n),
            )

    def inject_fault(self, code: int) -> None:
        with self.lock:
            self.fault = code
            self.finger.halt()


class RobotiqModbusServer:
    """The pymodbus server on its own event loop in a thread; `start()` returns once it listens."""

    def __init__(self, host: str = "127.0.0.3", port: int = 0, device_id: int = rq.DEFAULT_DEVICE_ID,
                 model: Robotiq2F85Model | None = None, transport: str = "tcp", serial_port: str | None = None,
                 baudrate: int = rq.DEFAULT_BAUDRATE):
        if transport not in ("tcp", "rtu"):
            raise ValueError(f"transport must be tcp or rtu, not {transport!r}")
        if transport == "rtu" and not serial_port:
            raise ValueError("an RTU server needs serial_port")
        self.host, self.port, self.device_id = host, port, device_id
        self.model = model if model is not None else Robotiq2F85Model()
        self.transport, self.serial_port, self.baudrate = transport, serial_port, baudrate
        self.requests = 0
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._error: BaseException | None = None

    def _device(self) -> SimDevice:
        return SimDevice(
            id=self.device_id,
            simdata=[
                SimData(rq.OUTPUT_ADDRESS, count=rq.REGISTER_COUNT, values=0, datatype=DataType.REGISTERS),
                SimData(rq.INPUT_ADDRESS, count=rq.REGISTER_COUNT, values=0, datatype=DataType.REGISTERS,
                        readonly=True),
            ],
            action=self._action,
        )

    async def _action(self, function_code: int, start_address: int, address: int, count: int,
                      registers: list[int], set_values: list[int] | list[bool] | None) -> ExcCodes | None:
        """Called by pymodbus on every access: apply command writes, compute the status before reads."""
        self.requests += 1
        out = rq.OUTPUT_ADDRESS - start_address
        if set_values is not None and rq.OUTPUT_ADDRESS <= address < rq.OUTPUT_ADDRESS + rq.REGISTER_COUNT:
            regs = list(registers[out:out + rq.REGISTER_COUNT])
            for i, value in enumerate(set_values):
                if address - rq.OUTPUT_ADDRESS + i < rq.REGISTER_COUNT:
                    regs[address - rq.OUTPUT_ADDRESS + i] = int(value)
            self.model.write(rq.Request.from_registers(regs))
        if set_values is None and address + count > rq.INPUT_ADDRESS:
            inp = rq.INPUT_ADDRESS - start_address
            registers[inp:inp + rq.REGISTER_COUNT] = self.model.status().registers()
        return None

    def start(self) -> RobotiqModbusServer:
        self._thread = threading.Thread(target=self._run, name=f"robotiq-server-{self.transport}", daemon=True)
        self._thread.start()
        self._ready.wait(5.0)
        if self._error is not None:
            raise self._error
        if not self._ready.is_set():
            raise RuntimeError("the Robotiq Modbus server did not start within 5 s")
        return self

    def _run(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        try:
            loop.run_until_complete(self._serve())
        except BaseException as exc:  # noqa: BLE001 - handed to start() in the other thread
            self._error = exc
            self._ready.set()
        finally:
            loop.close()

    async def _serve(self) -> None:
        if self.transport == "tcp":
            server = ModbusTcpServer(self._device(), framer=FramerType.SOCKET, address=(self.host, self.port))
        else:
            server = ModbusSerialServer(self._device(), framer=FramerType.RTU, port=self.serial_port,
                                        baudrate=self.baudrate, timeout=0.5, reconnect_delay=0)
        self._server = server
        await server.serve_forever(background=True)
        if self.transport == "tcp":
            self.port = server.transport.sockets[0].getsockname()[1]
        self._ready.set()
        await server.serving

    def stop(self) -> None:
        if self._loop is not None and self._server is not None and self._loop.is_running():
            asyncio.run_coroutine_threadsafe(self._server.shutdown(), self._loop).result(timeout=5.0)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def __enter__(self) -> RobotiqModbusServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="A Robotiq 2F-85 Modbus server on loopback (register map + "
                                                 "simulated finger).")
    parser.add_argument("--host", default="127.0.0.3")
    parser.add_argument("--port", type=int, default=502)
    parser.add_argument("--rtu", metavar="SERIAL_PORT", help="serve Modbus RTU on this serial port instead of TCP")
    parser.add_argument("--object-width-mm", type=float, default=30.0, help="negative: no object")
    parser.add_argument("--status-lag-ms", type=float, default=0.0, help="act on each command this much later")
    args = parser.parse_args(argv)
    model = Robotiq2F85Model(object_width_mm=args.object_width_mm if args.object_width_mm >= 0 else None,
                             status_lag_s=args.status_lag_ms / 1000.0)
    server = RobotiqModbusServer(args.host, args.port, model=model, transport="rtu" if args.rtu else "tcp",
                                 serial_port=args.rtu).start()
    where = args.rtu if args.rtu else f"{server.host}:{server.port}"
    serve_in_foreground(f"Robotiq 2F-85 Modbus server on {where}, unit {server.device_id}", server.stop)


if __name__ == "__main__":
    main()
