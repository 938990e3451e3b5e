"""What the control script that ur_rtde uploads does on a UR controller, emulated for the loopback peer.

`RTDEControlInterface` uploads a URScript program (`def rtde_control(): ...`, to port 30003) and then talks
to it through RTDE registers, found by listening to ur_rtde 1.6.5 against this peer:
  - the script reports its state in `output_int_register_0`: 1 ready for a command, 2 done with it;
  - a command is `input_int_register_0` (moveL = 3, stopL = 33, ...) with its arguments in
    `input_double_register_0..` (moveL: the pose [x, y, z, rx, ry, rz] in 0-5, speed 6, acceleration 7);
  - ur_rtde waits for 2, then writes command 0, and the script goes back to 1;
  - the controller reports the program as running in `robot_status_bits` bit 1 and `runtime_state` 2.
A moveL moves the TCP along a straight line at the commanded speed; the command is done when it arrives.
Hostile switches: `moves_hang` (a moveL that never completes), a protective stop (the motion halts and the
controller stops the program), a program that never starts (`never_start`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

SCRIPT_READY, SCRIPT_DONE = 1, 2
CMD_NONE, CMD_MOVEL, CMD_STOPL = 0, 3, 33


@dataclass
class Motion:
    start: list[float]
    target: list[float]
    start_s: float
    duration_s: float

    def pose_at(self, now_s: float) -> tuple[list[float], bool]:
        """(pose, arrived) at a moment; position and rotation vector interpolated linearly."""
        f = 1.0 if self.duration_s <= 0 else min(1.0, (now_s - self.start_s) / self.duration_s)
        return [a + (b - a) * f for a, b in zip(self.start, self.target, strict=True)], f >= 1.0


@dataclass
class ControlProgram:
    """The uploaded control script's state; the peer's lock guards it."""

    running: bool = False
    never_start: bool = False
    moves_hang: bool = False
    busy: bool = False
    state_register: int = 0  # output_int_register_0
    motion: Motion | None = None
    commands: list[int] = field(default_factory=list)  # every command the script took, in order
    stop_scripts: int = 0  # programs with a stopl() sent to the script port (clothcli's emergency stop)
    stop_script_at_s: float = 0.0

    def script_received(self, text: str) -> None:
        if "stopl(" in text and "rtde_control" not in text:
            self.stop_scripts += 1
            self.stop_script_at_s = time.monotonic()
            self.halt(stop_program=True)
            return
        if "rtde_control" in text and not self.never_start:
            self.running, self.busy, self.state_register = True, False, SCRIPT_READY

    def halt(self, stop_program: bool = False) -> None:
        self.motion = None
        if stop_program:
            self.running, self.busy, self.state_register = False, False, 0

    def on_inputs(self, values: dict[str, object], tcp_pose: list[float], now_s: float) -> None:
        """A data package from the client: a new command, or command 0 after one was done."""
        if not self.running or "input_int_register_0" not in values:
            return
        cmd = int(values["input_int_register_0"])
        if cmd == CMD_NONE:
            if self.state_register == SCRIPT_DONE:
                self.state_register, self.busy = SCRIPT_READY, False
            return
        if self.busy or self.state_register != SCRIPT_READY:
            return
        self.busy = True
        self.commands.append(cmd)
        doubles = [float(values.get(f"input_double_register_{i}", 0.0)) for i in range(8)]
        if cmd == CMD_MOVEL:
            target, speed = doubles[:6], max(doubles[6], 1e-6)
            distance = math.dist(tcp_pose[:3], target[:3])
            self.motion = Motion(list(tcp_pose), target, now_s, math.inf if self.moves_hang else distance / speed)
            return
        if cmd == CMD_STOPL:
            self.motion = None
        self.state_register = SCRIPT_DONE  # every other command is done at once

    def advance(self, tcp_pose: list[float], now_s: float) -> list[float]:
        """The TCP pose now; a motion that arrived completes its moveL."""
        if self.motion is None:
            return tcp_pose
        pose, arrived = self.motion.pose_at(now_s)
        if arrived:
            self.motion = None
            self.state_register = SCRIPT_DONE
        return pose
