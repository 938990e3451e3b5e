"""The simulated fingers behind the loopback gripper peers (WSG 50 and Robotiq 2F-85).

Two models share one small interface, so a peer does not care which one moves its fingers:
- KinematicFinger: closes and opens at the commanded speed in real time; an object of a given width between
  the fingers pushes back like a spring, and the fingers stop (blocked) when the force reaches the limit.
- WorldFinger: the fingers of the simulator's World (clothcli/sim/world.py), so a collection session over the
  peer closes on the simulated garment and the GelSight frames match what the gripper reports. Its clock is
  the World's; it moves only when the simulation advances.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from clothcli.rig.protocols import GripperReading


class Finger(Protocol):
    realtime: bool  # True: moves with the wall clock, so a peer must poll it between requests

    def position(self, target_width_mm: float, speed_mm_s: float, force_limit_n: float) -> None:
        """Move toward an opening width; closing onto an object stops at the force limit."""
        ...

    def close(self, speed_mm_s: float, force_limit_n: float) -> None:
        """Close until the force limit (or fully closed)."""
        ...

    def halt(self) -> None: ...
    def sample(self) -> GripperReading: ...


@dataclass
class _Motion:
    start_width_mm: float
    end_width_mm: float  # where the motion ends: the target, or the width at which the force limit is reached
    speed_mm_s: float
    start_s: float
    blocks: bool  # ends on the object at the force limit


class KinematicFinger:
    """Fingers that move at constant speed; an object of `object_width_mm` (None: nothing) acts as a spring."""

    realtime = True

    def __init__(self, width_mm: float = 110.0, object_width_mm: float | None = 30.0,
                 stiffness_n_per_mm: float = 4.0, clock: Callable[[], float] = time.monotonic):
        self.object_width_mm = object_width_mm
        self.stiffness_n_per_mm = stiffness_n_per_mm
        self._clock = clock
        self._motion = _Motion(width_mm, width_mm, 1.0, clock(), False)

    def _width_at(self, now_s: float) -> float:
        m = self._motion
        travelled = m.speed_mm_s * max(0.0, now_s - m.start_s)
        if m.end_width_mm < m.start_width_mm:
            return max(m.end_width_mm, m.start_width_mm - travelled)
        return min(m.end_width_mm, m.start_width_mm + travelled)

    def _force_at(self, width_mm: float) -> float:
        if self.object_width_mm is None or width_mm >= self.object_width_mm:
            return 0.0
        return self.stiffness_n_per_mm * (self.object_width_mm - width_mm)

    def position(self, target_width_mm: float, speed_mm_s: float, force_limit_n: float) -> None:
        now = self._clock()
        width = self._width_at(now)
        end, blocks = target_width_mm, False
        if self.object_width_mm is not None and target_width_mm < width:
            blocked_at = self.object_width_mm - force_limit_n / self.stiffness_n_per_mm
            if blocked_at > target_width_mm:
                end, blocks = min(width, blocked_at), True
        self._motion = _Motion(width, end, speed_mm_s, now, blocks)

    def close(self, speed_mm_s: float, force_limit_n: float) -> None:
        self.position(0.0, speed_mm_s, force_limit_n)

    def halt(self) -> None:
        now = self._clock()
        width = self._width_at(now)
        self._motion = _Motion(width, width, 1.0, now, False)

    def sample(self) -> GripperReading:
        now = self._clock()
        width = self._width_at(now)
        m = self._motion
        moving = width != m.end_width_mm
        return GripperReading(width_mm=width, force_n=self._force_at(width), moving=moving,
                              blocked=m.blocks and not moving, time_s=now)


class WorldFinger:
    """The simulated World's gripper: `begin_closure` for grasps, `open_gripper` for every other move.

    The peer touches the World only while it handles a request, i.e. while the driver's thread waits for the
    reply, so the World is never used from two threads at once.
    """

    realtime = False

    def __init__(self, world: Any):
        self.world = world

    def position(self, target_width_mm: float, speed_mm_s: float, force_limit_n: float) -> None:
        self.world.open_gripper(target_width_mm, speed_mm_s)  # advances the World's clock by the move's duration

    def close(self, speed_mm_s: float, force_limit_n: float) -> None:
        self.world.begin_closure(speed_mm_s, force_limit_n)

    def halt(self) -> None:
        self.world.stop_gripper()

    def sample(self) -> GripperReading:
        return self.world.gripper_reading()
