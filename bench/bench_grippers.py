"""Gripper driver benchmarks on loopback: how fast a reading (width, force, state) comes back.

    .venv/bin/python bench/bench_grippers.py [--reads N]

The collection samples the gripper once per GelSight frame (30 fps: 33 ms per frame), so a reading must take
well under that. WSG 50: three queries over TCP to the loopback peer. Robotiq 2F-85: one FC03 read of the
status registers over Modbus TCP, and over Modbus RTU on a pseudo-terminal pair (no baud-rate delay: a real
115200-baud line adds about 2 ms per request/response pair). Real devices add their own processing time.
"""

from __future__ import annotations

import argparse
import statistics
import time

from pymodbus.client import ModbusSerialClient, ModbusTcpClient
from pymodbus.framer import FramerType
from rich.console import Console
from rich.table import Table

from clothcli.rig.robotiq import Robotiq2F85Gripper
from clothcli.rig.wsg50 import Wsg50Gripper
from clothcli.testing.peers.pty_link import PtyLink
from clothcli.testing.peers.robotiq_server import RobotiqModbusServer
from clothcli.testing.peers.wsg50_peer import Wsg50Peer


def _time_reads(gripper, reads: int) -> list[float]:
    gripper.read()
    times = []
    for _ in range(reads):
        t0 = time.perf_counter()
        gripper.read()
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--reads", type=int, default=500)
    args = parser.parse_args()
    rows = []
    with Wsg50Peer("127.0.0.2", 0) as peer, Wsg50Gripper("127.0.0.2", peer.port) as wsg:
        rows.append(("WSG 50, TCP (3 queries)", _time_reads(wsg, args.reads)))
    with RobotiqModbusServer("127.0.0.3", 0) as server:
        tcp = Robotiq2F85Gripper(lambda: ModbusTcpClient("127.0.0.3", port=server.port, timeout=1.0), "tcp")
        with tcp:
            rows.append(("Robotiq 2F-85, Modbus TCP", _time_reads(tcp, args.reads)))
    with PtyLink() as link, RobotiqModbusServer(transport="rtu", serial_port=link.paths[0]):
        rtu = Robotiq2F85Gripper(lambda: ModbusSerialClient(link.paths[1], framer=FramerType.RTU,
                                                            baudrate=115200, timeout=1.0), "rtu")
        with rtu:
            rows.append(("Robotiq 2F-85, Modbus RTU (pty)", _time_reads(rtu, args.reads)))
    table = Table(title=f"gripper read() on loopback, {args.reads} reads")
    for column in ("driver", "median ms", "p95 ms", "reads/s"):
        table.add_column(column, justify="right" if column != "driver" else "left")
    for name, times in rows:
        median = statistics.median(times)
        p95 = sorted(times)[int(0.95 * len(times)) - 1]
        table.add_row(name, f"{median:.2f}", f"{p95:.2f}", f"{1e3 / median:.0f}")
    Console().print(table)


if __name__ == "__main__":
    main()
