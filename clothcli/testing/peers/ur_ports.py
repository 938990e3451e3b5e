"""The UR controller's other two ports that ur_rtde's control interface uses, for the loopback peer.

- Dashboard server, port 29999: a banner line on connect, then one answer line per command line. ur_rtde
  1.6.5 asks `PolyscopeVersion`, `get serial number` and (e-Series) `is in remote control`.
- Script port, port 30003 (the "real-time" client interface): accepts URScript programs; ur_rtde uploads its
  control script here, clothcli's emergency stop sends a `stopl()` program here.
Hostile switches: a dashboard that accepts and never says anything, one that reports local control.
"""

from __future__ import annotations

import socket
import threading
from collections.abc import Callable

DASHBOARD_PORT = 29999
SCRIPT_PORT = 30003
BANNER = "Connected: Universal Robots Dashboard Server"


def dashboard_answer(line: str, version: tuple[int, int, int, int], remote_control: bool) -> str:
    command = line.strip()
    if command == "PolyscopeVersion":
        return f"URSoftware {'.'.join(map(str, version))} (loopback)"
    if command == "get serial number":
        return "20185500042"
    if command == "is in remote control":
        return "true" if remote_control else "false"
    if command == "robotmode":
        return "Robotmode: RUNNING"
    if command == "safetystatus":
        return "Safetystatus: NORMAL"
    if command == "programState":
        return "STOPPED"
    return f"could not understand: '{command}'"


def listening_socket(host: str, port: int) -> socket.socket:
    """A TCP listener on host:port whose accept() wakes every 0.1 s (so its loop can see a stop)."""
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind((host, port))
    server.listen(4)
    server.settimeout(0.1)
    return server


class LineServer:
    """A TCP listener that hands each accepted connection to `serve(conn)` on a thread of its own."""

    def __init__(self, host: str, port: int, serve: Callable[[socket.socket], None]):
        self.host, self.port, self._serve = host, port, serve
        self._server: socket.socket | None = None
        self._stop = threading.Event()
        self._conns: list[socket.socket] = []

    def start(self) -> LineServer:
        self._server = listening_socket(self.host, self.port)
        threading.Thread(target=self._accept, daemon=True, name=f"ur-port-{self.port}").start()
        return self

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            self._conns.append(conn)
            threading.Thread(target=self._run, args=(conn,), daemon=True).start()

    def _run(self, conn: socket.socket) -> None:
        try:
            self._serve(conn)
        except OSError:
            pass
        finally:
            conn.close()

    def stop(self) -> None:
        self._stop.set()
        if self._server is not None:
            self._server.close()
        for conn in self._conns:
            try:
                conn.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            conn.close()


def serve_dashboard(conn: socket.socket, version: tuple[int, int, int, int], remote_control: Callable[[], bool],
                    silent: Callable[[], bool], stop: threading.Event) -> None:
    if silent():
        stop.wait()  # accepted, never a word: a hung dashboard server
        return
    conn.sendall((BANNER + "\n").encode())
    buffer = b""
    conn.settimeout(0.2)
    while not stop.is_set():
        try:
            chunk = conn.recv(4096)
        except TimeoutError:
            continue
        if not chunk:
            return
        buffer += chunk
        while b"\n" in buffer:
            line, buffer = buffer.split(b"\n", 1)
            conn.sendall((dashboard_answer(line.decode(errors="replace"), version, remote_control()) + "\n").encode())


def receive_script(conn: socket.socket, idle_s: float = 0.2) -> str:
    """A program sent to the script port: everything until the sender closes or pauses."""
    conn.settimeout(idle_s)
    chunks = []
    while True:
        try:
            chunk = conn.recv(65536)
        except TimeoutError:
            break
        if not chunk:
            break
        chunks.append(chunk)
    return b"".join(chunks).decode(errors="replace")
