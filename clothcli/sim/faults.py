"""Injected device faults of the simulated rig, drawn per iteration from the rig file's probabilities.

`sim.faults` in the rig file gives one probability per kind; 1.0 forces the fault in every iteration
(what the tests use), 0 switches it off. What each fault does (the devices raise at these moments):
- gripper_timeout: a gripper read during the closure, 0.1-0.5 s after it started (or when the fingers stop,
  if sooner), raises DeviceTimeout (and keeps raising) until the gripper is told to move, release, home or stop;
- gelsight_frame_drop: 1-3 frames of the closure are lost: read() returns the next frame LATE (its time_s
  jumps by the lost frame periods); nothing is raised;
- gelsight_disconnect: from a frame 2-8 frames into the closure on, tactile read() raises
  SensorDisconnected until connect() is called or the next iteration begins;
- arm_protective_stop: the first downward move below the safe height stops half way and raises
  ProtectiveStop; state() reports the stop until the next move (which unlocks it, as a driver would);
- depth_missing: the first depth read of the iteration raises DeviceTimeout; a retry gets a frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from clothcli.errors import DeviceError, RigConfigError

FAULT_KINDS = ("gripper_timeout", "gelsight_frame_drop", "gelsight_disconnect", "arm_protective_stop",
               "depth_missing")


class DeviceTimeout(DeviceError):
    """A device did not answer in time."""


class SensorDisconnected(DeviceError):
    """The tactile sensor's stream went away."""


class ProtectiveStop(DeviceError):
    """The arm stopped itself on a (simulated) collision."""


def fault_probabilities(sim_section: dict) -> dict[str, float]:
    raw = (sim_section or {}).get("faults", {}) or {}
    if not isinstance(raw, dict):
        raise RigConfigError("sim.faults must be a mapping of fault kind → probability")
    out = {}
    for kind, value in raw.items():
        if kind not in FAULT_KINDS:
            raise RigConfigError(f"sim.faults.{kind} is not a fault kind; kinds: {', '.join(FAULT_KINDS)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 1.0:
            raise RigConfigError(f"sim.faults.{kind}: expected a probability in [0, 1], got {value!r}")
        out[kind] = float(value)
    return {kind: out.get(kind, 0.0) for kind in FAULT_KINDS}


@dataclass
class FaultPlan:
    """The faults armed for one iteration, with the seeded moment of each."""

    gripper_timeout_after_s: float | None = None
    dropped_frames: frozenset[int] = field(default_factory=frozenset)  # closure frame numbers lost
    disconnect_at_frame: int | None = None
    protective_stop: bool = False
    depth_missing: bool = False


def draw_faults(probabilities: dict[str, float], rng: np.random.Generator) -> FaultPlan:
    u = rng.random(len(FAULT_KINDS))
    armed = {kind: bool(u[i] < probabilities.get(kind, 0.0)) for i, kind in enumerate(FAULT_KINDS)}
    n_drop = int(rng.integers(1, 4))
    drops = frozenset(int(f) for f in rng.choice(np.arange(2, 20), size=n_drop, replace=False))
    return FaultPlan(
        gripper_timeout_after_s=float(rng.uniform(0.1, 0.5)) if armed["gripper_timeout"] else None,
        dropped_frames=drops if armed["gelsight_frame_drop"] else frozenset(),
        disconnect_at_frame=int(rng.integers(2, 9)) if armed["gelsight_disconnect"] else None,
        protective_stop=armed["arm_protective_stop"],
        depth_missing=armed["depth_missing"],
    )
