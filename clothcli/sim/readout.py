"""What a real rig's gripper and camera report, as opposed to what happened: noise, offsets, quanta, jitter.

A gripper does not measure the force on the cloth: the WSG 50 estimates it from its motor current (its
fieldbus reports force in 1/100 N and width in 1/100 mm, but the estimate carries the mechanism's
friction: an offset left after the tare at the start of each grasp, a gain error per session, ripple per
reading), and its fingers bend under load, so the reported width is the motor's, not the fingertips'.
A Robotiq 2F-85 reports only the motor current (gCU, 10 mA steps) and a position byte (85 mm over about 227
steps), so its force comes in steps of several newtons. Neither closes at exactly the commanded speed, nor
switches from the fast approach to the slow closure at exactly the same width. A USB camera's frames come
with timing jitter and, now and then, a dropped frame.

The numbers are assumptions about such devices (no datasheet gives them): set them per rig file under
`sim.readout` (see READOUT_DEFAULTS) and `sim.readout.model: wsg50 | robotiq | ideal`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

from clothcli.errors import RigConfigError


@dataclass(frozen=True)
class ReadoutSpec:
    model: str = "wsg50"
    force_quantum_n: float = 0.01  # resolution of the reported force
    width_quantum_mm: float = 0.01  # resolution of the reported width
    force_offset_sd_n: float = 0.15  # left after the tare, per grasp (mechanism friction)
    force_gain_sd: float = 0.06  # calibration error of the current → force estimate, per session
    force_noise_sd_n: float = 0.25  # per reading (current ripple)
    finger_compliance_mm_per_n: float = 0.012  # fingers bend under load: the reported width is the motor's
    speed_jitter: float = 0.08  # relative error of the closing speed, per grasp
    approach_margin_sd_mm: float = 0.5  # where the fast approach hands over to the slow closure, per grasp
    frame_jitter_s: float = 0.002  # camera frame timing
    frame_drop: float = 0.02  # chance that a camera frame is lost


READOUT_DEFAULTS: dict[str, ReadoutSpec] = {
    "wsg50": ReadoutSpec(),
    # gCU in 10 mA steps × force_per_ma (0.4 N/mA in the driver's default calibration) = 4 N per step;
    # gPO in ~0.37 mm steps over the 85 mm stroke
    "robotiq": ReadoutSpec(model="robotiq", force_quantum_n=4.0, width_quantum_mm=85.0 / 227.0, force_offset_sd_n=1.0,
                           force_gain_sd=0.15, force_noise_sd_n=1.0, finger_compliance_mm_per_n=0.02,
                           speed_jitter=0.05, approach_margin_sd_mm=0.5),
    "ideal": ReadoutSpec(model="ideal", force_quantum_n=0.0, width_quantum_mm=0.0, force_offset_sd_n=0.0,
                         force_gain_sd=0.0, force_noise_sd_n=0.0, finger_compliance_mm_per_n=0.0, speed_jitter=0.0,
                         approach_margin_sd_mm=0.0, frame_jitter_s=0.0, frame_drop=0.0),
}


def readout_spec(sim_section: dict | None) -> ReadoutSpec:
    """The rig file's `sim.readout` (a model name and any fields to override), checked."""
    raw = dict((sim_section or {}).get("readout") or {})
    model = str(raw.pop("model", "wsg50"))
    if model not in READOUT_DEFAULTS:
        raise RigConfigError(f"sim.readout.model: {model!r} is not one of {', '.join(READOUT_DEFAULTS)}")
    known = {f.name for f in fields(ReadoutSpec)} - {"model"}
    unknown = sorted(set(raw) - known)
    if unknown:
        raise RigConfigError(f"sim.readout: unknown field(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    values = {}
    for key, value in raw.items():
        try:
            values[key] = float(value)
        except (TypeError, ValueError):
            raise RigConfigError(f"sim.readout.{key}: expected a number, got {value!r}") from None
        if values[key] < 0 or not math.isfinite(values[key]):
            raise RigConfigError(f"sim.readout.{key}: must be a finite number >= 0, got {value!r}")
    if values.get("frame_drop", 0.0) >= 1.0:
        raise RigConfigError("sim.readout.frame_drop: must be below 1")
    return replace(READOUT_DEFAULTS[model], **values)


def _quantise(value: float, quantum: float) -> float:
    return float(round(value / quantum) * quantum) if quantum > 0 else float(value)


@dataclass
class GraspReadout:
    """One grasp's errors, drawn when the closure starts (the tare), applied to every reading."""

    spec: ReadoutSpec
    gain: float
    offset_n: float
    rng: np.random.Generator

    @classmethod
    def draw(cls, spec: ReadoutSpec, session_gain: float, rng: np.random.Generator) -> GraspReadout:
        return cls(spec, session_gain, float(rng.normal(0.0, spec.force_offset_sd_n)), rng)

    def force_n(self, true_force_n: float) -> float:
        noisy = self.gain * true_force_n + self.offset_n + float(self.rng.normal(0.0, self.spec.force_noise_sd_n))
        return max(_quantise(noisy, self.spec.force_quantum_n), 0.0)

    def width_mm(self, true_width_mm: float, true_force_n: float) -> float:
        motor = true_width_mm + self.spec.finger_compliance_mm_per_n * true_force_n
        return max(_quantise(motor, self.spec.width_quantum_mm), 0.0)


def session_gain(spec: ReadoutSpec, rng: np.random.Generator) -> float:
    return float(np.clip(1.0 + rng.normal(0.0, spec.force_gain_sd), 0.5, 1.5))


def frame_period_s(spec: ReadoutSpec, fps: float, rng: np.random.Generator) -> float:
    """Time to the next delivered frame: one period with jitter, or more when frames are dropped."""
    periods = 1
    while spec.frame_drop > 0 and rng.random() < spec.frame_drop and periods < 5:
        periods += 1
    jitter = float(np.clip(rng.normal(0.0, spec.frame_jitter_s), -0.3 / fps, 0.3 / fps)) if spec.frame_jitter_s else 0.0
    return periods / fps + jitter
