"""A UR controller's RTDE server (port 30004) on loopback, speaking RTDE protocol version 2 byte for byte.

It exists so that the `ur_rtde` arm driver is tested against the real library talking the real wire format,
not a mock. It serves the controller's output variables (TCP pose, robot mode, safety mode and bits, ...) at
the frequency the client asks for, and can be told to enter a protective stop, fall silent, or drop the
connection. With `control=True` it is a whole controller for ur_rtde's control interface: the dashboard
server (29999), the script port (30003) and the uploaded control script's registers (ur_program.py), so a
real `moveL` through ur_rtde moves the peer's TCP.

Hostile controllers, each found to hang or kill a process that runs ur_rtde directly:
  `no_pause_ack`             streams data packages but never acknowledges a PAUSE;
  `silent_after=N`           answers the first N connections, then accepts and says nothing (a controller
                             that passed the pre-flight handshake and then hung);
  `malformed_recipe_after=N` after N connections, the output recipe reply has a size field below the header
                             size (ur_rtde then waits forever inside its constructor);
  `undersized_packet_after=N` after N connections, a packet with such a size follows the start reply (ur_rtde
                             throws std::length_error on its receive thread: the process aborts);
  `reset_clients()`          resets every connection (RST) in the middle of streaming;
  `dashboard_silent`, `remote_control=False`, `program.never_start`, `program.moves_hang`.

Wire format (Universal Robots, "Real-Time Data Exchange (RTDE) Guide"): every packet is
`u16 size (big-endian, includes the 3-byte header) | u8 type | payload`; all numbers big-endian.
  'V' REQUEST_PROTOCOL_VERSION  client: u16 version        → server: u8 accepted
  'v' GET_URCONTROL_VERSION     client: -                  → server: u32 major, minor, bugfix, build
  'O' SETUP_OUTPUTS (v2)        client: f64 Hz, names csv  → server: u8 recipe id, types csv (NOT_FOUND)
  'I' SETUP_INPUTS              client: names csv          → server: u8 recipe id, types csv
  'S' START / 'P' PAUSE         client: -                  → server: u8 accepted
  'U' DATA_PACKAGE              server: u8 recipe id, the recipe's values in order
  'M' TEXT_MESSAGE (v2)         server: u8 len, message, u8 len, source, u8 warning level

What ur_rtde 1.6.5's RTDEReceiveInterface does, found by listening: it connects to 30004 only (no
dashboard 29999, no script port 30002), sends V(2), sends v twice, O with its variable list (a trailing
empty name when it builds the list itself), then S, and reads U packages on a background thread.
The control interface also uploads a URScript program to port 30002 and waits for it to run on the
controller; that part has no peer here (see clothcli/rig/ur_rtde.py).

Run it by hand: `python -m clothcli.testing.peers.rtde_peer 127.0.0.11` (commands on stdin, see serve_stdin).
"""

from __future__ import annotations

import argparse
import json
import select
import socket
import struct
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field

from clothcli.rig.rtde_wire import HEADER, RTDE_PORT, decode_values, encode, encode_text_message, encode_values
from clothcli.testing.peers.ur_ports import (
    DASHBOARD_PORT,
    SCRIPT_PORT,
    LineServer,
    listening_socket,
    receive_script,
    serve_dashboard,
)
from clothcli.testing.peers.ur_program import ControlProgram

# RTDE robot_mode and safety_mode values (RTDE guide, "Field names and associated types")
ROBOT_MODE_RUNNING = 7
SAFETY_MODE_NORMAL = 1
SAFETY_MODE_PROTECTIVE_STOP = 3
SAFETY_BIT_NORMAL = 1 << 0
SAFETY_BIT_PROTECTIVE_STOPPED = 1 << 2
SAFETY_BIT_STOPPED_DUE_TO_SAFETY = 1 << 10

# the controller's output variables this peer knows (a subset of the RTDE guide's table)
OUTPUT_TYPES = {
    "timestamp": "DOUBLE",
    "target_q": "VECTOR6D", "target_qd": "VECTOR6D", "target_qdd": "VECTOR6D",
    "target_current": "VECTOR6D", "target_moment": "VECTOR6D",
    "actual_q": "VECTOR6D", "actual_qd": "VECTOR6D", "actual_current": "VECTOR6D",
    "joint_control_output": "VECTOR6D",
    "actual_TCP_pose": "VECTOR6D", "actual_TCP_speed": "VECTOR6D", "actual_TCP_force": "VECTOR6D",
    "target_TCP_pose": "VECTOR6D", "target_TCP_speed": "VECTOR6D",
    "actual_digital_input_bits": "UINT64", "actual_digital_output_bits": "UINT64",
    "joint_temperatures": "VECTOR6D", "actual_execution_time": "DOUBLE",
    "robot_mode": "INT32", "joint_mode": "VECTOR6INT32", "safety_mode": "INT32",
    "actual_tool_accelerometer": "VECTOR3D", "speed_scaling": "DOUBLE", "target_speed_fraction": "DOUBLE",
    "actual_momentum": "DOUBLE", "actual_main_voltage": "DOUBLE", "actual_robot_voltage": "DOUBLE",
    "actual_robot_current": "DOUBLE", "actual_joint_voltage": "VECTOR6D", "runtime_state": "UINT32",
    "standard_analog_input0": "DOUBLE", "standard_analog_input1": "DOUBLE",
    "standard_analog_output0": "DOUBLE", "standard_analog_output1": "DOUBLE",
    "robot_status_bits": "UINT32", "safety_status_bits": "UINT32",
    "ft_raw_wrench": "VECTOR6D", "payload": "DOUBLE", "payload_cog": "VECTOR3D", "payload_inertia": "VECTOR6D",
}
OUTPUT_TYPES.update({f"output_int_register_{i}": "INT32" for i in range(48)})
OUTPUT_TYPES.update({f"output_double_register_{i}": "DOUBLE" for i in range(48)})
OUTPUT_TYPES.update({f"output_bit_register_{i}": "BOOL" for i in range(64, 128)})
INPUT_TYPES = {f"input_int_register_{i}": "INT32" for i in range(48)}
INPUT_TYPES.update({f"input_double_register_{i}": "DOUBLE" for i in range(48)})


@dataclass
class ControllerState:
    """What the simulated controller reports; the peer's lock guards it."""

    tcp_pose: list[float] = field(default_factory=lambda: [0.1, -0.4, 0.3, 3.14159265, 0.0, 0.0])
    robot_mode: int = ROBOT_MODE_RUNNING
    safety_mode: int = SAFETY_MODE_NORMAL
    safety_status_bits: int = SAFETY_BIT_NORMAL
    runtime_state: int = 1  # STOPPED
    start_time: float = field(default_factory=time.monotonic)
    program: ControlProgram = field(default_factory=ControlProgram)

    def value(self, name: str):
        if name == "timestamp":
            return time.monotonic() - self.start_time
        if name in ("actual_TCP_pose", "target_TCP_pose"):
            return self.tcp_pose
        if name == "runtime_state":
            return 2 if self.program.running else self.runtime_state  # PLAYING while a program runs
        if name == "robot_status_bits":
            return 1 | (2 if self.program.running else 0)  # bit 0 power on, bit 1 program running
        if name == "output_int_register_0":
            return self.program.state_register
        if name in ("robot_mode", "safety_mode", "safety_status_bits"):
            return getattr(self, name)
        kind = OUTPUT_TYPES[name]
        zeros = {"VECTOR6D": [0.0] * 6, "VECTOR3D": [0.0] * 3, "VECTOR6INT32": [0] * 6, "VECTOR6UINT32": [0] * 6}
        return zeros.get(kind, False if kind == "BOOL" else 0)


class RTDEPeer:
    """The RTDE server of one simulated UR controller, bound to host:30004 (each test its own 127.0.0.x)."""

    def __init__(self, host: str = "127.0.0.11", port: int = RTDE_PORT, controller_version=(5, 11, 1, 108),
                 max_rate_hz: float = 500.0, control: bool = False, no_pause_ack: bool = False,
                 silent_after: int | None = None, malformed_recipe_after: int | None = None,
                 undersized_packet_after: int | None = None, dashboard_silent: bool = False,
                 remote_control: bool = True):
        self.host, self.port = host, port
        self.controller_version = controller_version
        self.max_rate_hz = max_rate_hz
        self.state = ControllerState()
        self.lock = threading.Lock()
        self.silent = False  # accept connections, never answer (a hung controller)
        self.control, self.no_pause_ack = control, no_pause_ack
        self.silent_after, self.malformed_recipe_after = silent_after, malformed_recipe_after
        self.undersized_packet_after = undersized_packet_after
        self.dashboard_silent, self.remote_control = dashboard_silent, remote_control
        self.connections = 0
        self._ports: list[LineServer] = []
        self.received: list[tuple[str, bytes]] = []  # every client packet, for tests
        self.data_packages_sent = 0
        self._server: socket.socket | None = None
        self._clients: list[socket.socket] = []
        self._threads: list[threading.Thread] = []
        self._stop = threading.Event()

    # --- control of the simulated controller -------------------------------------------------------
    def set_tcp_pose(self, pose: list[float]) -> None:
        with self.lock:
            self.state.tcp_pose = [float(v) for v in pose]

    def protective_stop(self, stopped: bool = True) -> None:
        with self.lock:
            if stopped:
                self.state.program.halt(stop_program=True)  # the controller stops the running program
            self.state.safety_mode = SAFETY_MODE_PROTECTIVE_STOP if stopped else SAFETY_MODE_NORMAL
            bits = SAFETY_BIT_PROTECTIVE_STOPPED | SAFETY_BIT_STOPPED_DUE_TO_SAFETY
            self.state.safety_status_bits = bits if stopped else SAFETY_BIT_NORMAL
        if stopped:
            self._broadcast(encode_text_message("C153A0: Protective Stop", "SAFETY", warning_level=1))

    def drop_clients(self) -> None:
        """Close every client connection at once, as a controller reboot or a pulled cable does."""
        for client in list(self._clients):
            _close(client)
        self._clients.clear()

    # --- lifecycle -----------------------------------------------------------------------------------
    def start(self) -> RTDEPeer:
        self._server = listening_socket(self.host, self.port)
        self._spawn(self._accept_loop)
        if self.control:
            self._ports = [
                LineServer(self.host, DASHBOARD_PORT, lambda conn: serve_dashboard(
                    conn, self.controller_version, lambda: self.remote_control, lambda: self.dashboard_silent,
                    self._stop)).start(),
                LineServer(self.host, SCRIPT_PORT, self._script).start(),
            ]
        return self

    def _script(self, conn: socket.socket) -> None:
        text = receive_script(conn)
        with self.lock:
            self.state.program.script_received(text)

    def reset_clients(self) -> None:
        """Reset every RTDE connection (RST, not a clean close), as a crashing controller does mid-stream."""
        for client in list(self._clients):
            try:
                client.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            except OSError:
                pass
            client.close()
        self._clients.clear()

    def stop(self) -> None:
        self._stop.set()
        for port in self._ports:
            port.stop()
        if self._server is not None:
            _close(self._server)
        self.drop_clients()
        for thread in self._threads:
            thread.join(timeout=2.0)

    def __enter__(self) -> RTDEPeer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _spawn(self, target, *args) -> None:
        thread = threading.Thread(target=target, args=args, daemon=True, name=f"rtde-peer-{self.host}")
        thread.start()
        self._threads.append(thread)

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                client, _ = self._server.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self._clients.append(client)
            self.connections += 1
            self._spawn(self._serve, client, self.connections)

    def _broadcast(self, packet: bytes) -> None:
        for client in list(self._clients):
            try:
                client.sendall(packet)
            except OSError:
                pass

    # --- one client --------------------------------------------------------------------------------
    def _serve(self, client: socket.socket, index: int) -> None:
        session = _Session(index=index)
        silent = self.silent_after is not None and index > self.silent_after
        client.settimeout(0.02)
        buffer = b""
        try:
            while not self._stop.is_set():
                try:
                    chunk = client.recv(4096)
                    if not chunk:
                        return
                    buffer += chunk
                except TimeoutError:
                    pass
                while len(buffer) >= HEADER.size:
                    size, type_byte = HEADER.unpack_from(buffer)
                    if size < HEADER.size or len(buffer) < size:
                        break
                    packet_type, payload, buffer = chr(type_byte), buffer[HEADER.size:size], buffer[size:]
                    self.received.append((packet_type, payload))
                    if not (self.silent or silent):
                        reply = self._answer(session, packet_type, payload)
                        if reply:
                            client.sendall(reply)
                if session.streaming and not (self.silent or silent):
                    self._stream(client, session)
        except OSError:
            return
        finally:
            _close(client)

    def _answer(self, session: _Session, packet_type: str, payload: bytes) -> bytes:
        if packet_type == "V":
            (version,) = struct.unpack(">H", payload[:2])
            session.protocol_version = version
            return encode("V", bytes([1 if version in (1, 2) else 0]))
        if packet_type == "v":
            return encode("v", struct.pack(">IIII", *self.controller_version))
        later = session.index
        if packet_type == "O" and self.malformed_recipe_after is not None and later > self.malformed_recipe_after:
            return HEADER.pack(1, ord("O"))  # a size field below the header's own 3 bytes
        if packet_type == "O":
            frequency_hz = struct.unpack(">d", payload[:8])[0] if session.protocol_version == 2 else 125.0
            names_raw = payload[8:] if session.protocol_version == 2 else payload
            names = [n for n in names_raw.decode().split(",") if n]
            types = [OUTPUT_TYPES.get(n, "NOT_FOUND") for n in names]
            ok = "NOT_FOUND" not in types and 0 < frequency_hz <= 500.0
            session.recipe_id = 1 if ok else 0
            session.names, session.types = (names, types) if ok else ([], [])
            session.period_s = 1.0 / min(frequency_hz, self.max_rate_hz) if ok else 0.0
            return encode("O", bytes([session.recipe_id]) + ",".join(types).encode())
        if packet_type == "I":
            names = [n for n in payload.decode().split(",") if n]
            types = [INPUT_TYPES.get(n, "NOT_FOUND") for n in names]
            if "NOT_FOUND" in types:
                return encode("I", bytes([0]) + ",".join(types).encode())
            recipe_id = len(session.input_recipes) + 1
            session.input_recipes[recipe_id] = (names, types)
            return encode("I", bytes([recipe_id]) + ",".join(types).encode())
        if packet_type == "S":
            session.streaming = bool(session.names)
            session.next_send = time.monotonic()
            reply = encode("S", bytes([1 if session.streaming else 0]))
            if self.undersized_packet_after is not None and later > self.undersized_packet_after:
                reply += HEADER.pack(1, ord("U"))
            return reply
        if packet_type == "P":
            if self.no_pause_ack:
                return b""  # and keeps streaming
            session.streaming = False
            return encode("P", bytes([1]))
        if packet_type == "U" and payload and payload[0] in session.input_recipes:
            names, types = session.input_recipes[payload[0]]
            values = dict(zip(names, decode_values(types, payload[1:]), strict=True))
            with self.lock:
                self.state.tcp_pose = self.state.program.advance(self.state.tcp_pose, time.monotonic())
                self.state.program.on_inputs(values, self.state.tcp_pose, time.monotonic())
        return b""  # unknown types get no reply

    def _stream(self, client: socket.socket, session: _Session) -> None:
        now = time.monotonic()
        if now < session.next_send:
            time.sleep(min(session.next_send - now, 0.02))
            return
        session.next_send = max(session.next_send + session.period_s, now)
        with self.lock:
            self.state.tcp_pose = self.state.program.advance(self.state.tcp_pose, now)  # a moveL goes on
            values = [self.state.value(name) for name in session.names]
        body = bytes([session.recipe_id]) + encode_values(session.types, values)
        client.sendall(encode("U", body))
        self.data_packages_sent += 1


@dataclass
class _Session:
    index: int = 1  # 1 for the peer's first connection
    input_recipes: dict[int, tuple[list[str], list[str]]] = field(default_factory=dict)
    protocol_version: int = 1
    recipe_id: int = 0
    names: list[str] = field(default_factory=list)
    types: list[str] = field(default_factory=list)
    period_s: float = 0.0
    streaming: bool = False
    next_send: float = 0.0


def _close(sock: socket.socket) -> None:
    try:
        sock.shutdown(socket.SHUT_RDWR)
    except OSError:
        pass
    sock.close()


COMMANDS_HELP = ("commands on stdin: pose X Y Z RX RY RZ | protective_stop | clear_stop | silent | drop | reset | "
                 "moves_hang | stats | quit")


def serve_stdin(peer: RTDEPeer, stdin, stdout) -> None:
    """Drive a peer in a process of its own from line commands; prints 'ready HOST PORT' once listening.

    ur_rtde's constructors hold Python's GIL while they wait on the socket, so the peer cannot run in the
    same process as the driver under test (it would never get to answer): tests start it with
    `python -m clothcli.testing.peers.rtde_peer HOST` and steer it through stdin.
    """
    peer.start()
    print(f"ready {peer.host} {peer.port}", file=stdout, flush=True)
    for line in stdin:
        words = line.split()
        if not words:
            continue
        command, args = words[0], words[1:]
        if command == "pose" and len(args) == 6:
            peer.set_tcp_pose([float(a) for a in args])
        elif command == "protective_stop":
            peer.protective_stop(True)
        elif command == "clear_stop":
            peer.protective_stop(False)
        elif command == "silent":
            peer.silent = True
        elif command == "drop":
            peer.drop_clients()
        elif command == "reset":
            peer.reset_clients()
        elif command == "moves_hang":
            with peer.lock:
                peer.state.program.moves_hang = True
        elif command == "stats":
            with peer.lock:
                program = peer.state.program
                stats = {"connections": peer.connections, "commands": program.commands,
                         "stop_scripts": program.stop_scripts, "stop_script_at_s": program.stop_script_at_s,
                         "program_running": program.running, "tcp_pose": peer.state.tcp_pose}
            print(f"ok stats {json.dumps(stats)}", file=stdout, flush=True)
            continue
        elif command == "quit":
            break
        else:
            print(f"unknown command {line.strip()!r}; {COMMANDS_HELP}", file=stdout, flush=True)
            continue
        print(f"ok {command}", file=stdout, flush=True)
    peer.stop()


class PeerProcess:
    """An RTDEPeer in a child process (see serve_stdin for why), steered by line commands; for tests and demos."""

    def __init__(self, host: str, timeout_s: float = 10.0, options: tuple[str, ...] = ()):
        self.host, self.timeout_s, self.options = host, timeout_s, tuple(options)
        self.process: subprocess.Popen | None = None

    def start(self) -> PeerProcess:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "clothcli.testing.peers.rtde_peer", self.host, *self.options],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )
        line = self._read_line()
        if not line.startswith("ready"):
            self.stop()
            raise RuntimeError(f"RTDE peer on {self.host} did not start: {line!r}")
        return self

    def _read_line(self) -> str:
        assert self.process is not None and self.process.stdout is not None
        ready, _, _ = select.select([self.process.stdout], [], [], self.timeout_s)
        if not ready:
            return "<no answer>"
        line = self.process.stdout.readline()
        if not line:
            self.process.wait(timeout=self.timeout_s)
            last = (self.process.stderr.read().strip().splitlines() or ["<no message>"])[-1]
            return f"<exited: {last}>"
        return line.strip()

    def command(self, text: str) -> str:
        assert self.process is not None and self.process.stdin is not None
        self.process.stdin.write(text + "\n")
        self.process.stdin.flush()
        answer = self._read_line()
        if not answer.startswith("ok"):
            raise RuntimeError(f"RTDE peer on {self.host}: {text!r} → {answer!r}")
        return answer

    def stats(self) -> dict:
        """What the controller saw: connections, the control script's commands, emergency-stop programs."""
        return json.loads(self.command("stats").split(" ", 2)[2])

    def stop(self) -> None:
        process, self.process = self.process, None
        if process is None:
            return
        try:
            if process.poll() is None:
                process.stdin.write("quit\n")
                process.stdin.flush()
            process.wait(timeout=self.timeout_s)
        except (OSError, subprocess.TimeoutExpired):
            process.kill()
            process.wait()
        for stream in (process.stdin, process.stdout, process.stderr):
            stream.close()

    def __enter__(self) -> PeerProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="A UR controller's RTDE server (and with --control its dashboard "
                                                 "and script ports) on loopback, steered from stdin.")
    parser.add_argument("host", nargs="?", default="127.0.0.11")
    parser.add_argument("--control", action="store_true", help="also serve ur_rtde's control interface")
    parser.add_argument("--no-pause-ack", action="store_true")
    parser.add_argument("--silent-after", type=int)
    parser.add_argument("--malformed-recipe-after", type=int)
    parser.add_argument("--undersized-packet-after", type=int)
    parser.add_argument("--dashboard-silent", action="store_true")
    parser.add_argument("--local-control", action="store_true", help="the dashboard says: not in remote control")
    parser.add_argument("--never-start", action="store_true", help="the uploaded control script never runs")
    args = parser.parse_args(argv)
    peer = RTDEPeer(args.host, control=args.control, no_pause_ack=args.no_pause_ack, silent_after=args.silent_after,
                    malformed_recipe_after=args.malformed_recipe_after,
                    undersized_packet_after=args.undersized_packet_after, dashboard_silent=args.dashboard_silent,
                    remote_control=not args.local_control)
    peer.state.program.never_start = args.never_start
    serve_stdin(peer, sys.stdin, sys.stdout)


if __name__ == "__main__":
    main()
