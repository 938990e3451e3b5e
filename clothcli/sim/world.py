"""The one simulated world that all sim devices (and the loopback WSG 50 peer) share.

It holds the garment, the cloth scene of the current iteration, the arm pose, the gripper closure and a
VIRTUAL clock: motions and frames advance it, nothing sleeps. Every per-iteration random choice is seeded
from (session seed, garment id, iteration index), so iteration k of a resumed session equals iteration k
of an uninterrupted one; the cloth resettles (new wrinkles) at each iteration, as a grasp disturbs it.
What the devices REPORT is not what happened: the gripper's force and width pass through a readout model
(readout.py: offsets, gain, ripple, quanta, bending fingers), the closure's speed and hand-over width
jitter, camera frames come with timing jitter and drops. What happened is kept as the simulator's ground
truth (`ground_truth()`: the grip's quality and its causes), stored with each iteration as `x_sim_*`
attributes for reports; nothing that learns reads them.
"""

from __future__ import annotations

import math

import numpy as np

from clothcli.rig.config import RigConfig
from clothcli.rig.protocols import GripperReading, Pose
from clothcli.sim.depth_camera import DepthRenderer, garment_colour, render_rgb
from clothcli.sim.drift import DriftMagnitudes, FrameDrift, draw_drift
from clothcli.sim.faults import FaultPlan, draw_faults, fault_probabilities
from clothcli.sim.garments import Garment, generate_garment
from clothcli.sim.gelsight import OpticalModel, load_calibration
from clothcli.sim.physics import Closure, decide_grip
from clothcli.sim.press import SMUDGE_HIDES_SHARE, PressGeometry, Smudge, build_press
from clothcli.sim.readout import GraspReadout, frame_period_s, readout_spec, session_gain
from clothcli.sim.rig_config import SimDepthConfig, SimTactileConfig, sim_device_config
from clothcli.sim.scene import Scene, build_scene
from clothcli.sim.sensors import SimSensor, choose_sensor, sensor_spec
from clothcli.sim.sensors import sensor_id as sim_sensor_id

ITERATION_CLOCK_S = 1000.0  # each iteration's clock starts at index × this (iterations never last that long)
STREAM_SCENE, STREAM_GRIP, STREAM_PRESS, STREAM_TACTILE, STREAM_DEPTH, STREAM_FAULTS, STREAM_RGB = range(1, 8)
STREAM_DRIFT = 8
STREAM_READOUT, STREAM_GEL = 10, 11
GEL_SMUDGE_PROBABILITY = 0.08  # default share of iterations with a deposit on the gel (`sim.gel_smudge_probability`)
# a deposit from a speck of dust to a fingertip's skin oil (a print is 8-12 mm across), letting 20-70 % of the light
# through at its centre: assumptions (no datasheet gives them), not tuned to a figure
SMUDGE_RADIUS_MM = (2.0, 6.0)
SMUDGE_OPACITY = (0.3, 0.8)


class World:
    def __init__(self, config: RigConfig, garment_id: int | None, garment_seed: int = 0, session_seed: int = 0):
        self.config = config
        self.session_seed = int(session_seed)
        self.garment_id = int(garment_id) if garment_id is not None else 0
        self.garment: Garment = generate_garment(int(garment_seed), self.garment_id)
        tactile: SimTactileConfig = sim_device_config(config, "tactile")
        self.fps = tactile.fps
        self.frame_width, self.frame_height = tactile.width, tactile.height
        self.sensor_model = tactile.model  # which real calibration the sensor is built on
        depth: SimDepthConfig = sim_device_config(config, "depth")
        self.K = np.asarray(depth.K, dtype=np.float64)
        self.T_cam_to_world = np.asarray(depth.T_cam_to_world, dtype=np.float64)
        self.depth_width, self.depth_height = depth.width, depth.height
        self.depth_rgb = depth.rgb  # also render a colour image (off by default: it costs)
        self.garment_rgb = garment_colour(int(garment_seed), self.garment_id)
        sim = config.sim or {}
        self.fault_probabilities = fault_probabilities(sim)
        self.drift_magnitudes = DriftMagnitudes.from_config(sim.get("drift"))
        self.approach_speed_mm_s = float(sim.get("gripper_approach_speed_mm_s", 200.0))
        self.readout = readout_spec(sim)
        self.force_gain = session_gain(self.readout, np.random.default_rng([self.session_seed, STREAM_READOUT]))
        self.smudge_probability = float(sim.get("gel_smudge_probability", GEL_SMUDGE_PROBABILITY))
        self.sensor_index = choose_sensor(self.session_seed, int(sim.get("n_sensors", 5)))
        self._sensor: SimSensor | None = None
        self._depth_renderer: DepthRenderer | None = None
        self.clock_s = 0.0
        self.arm_pose = Pose(0.0, 0.0, config.procedure.safe_height_m, 0.0)
        self.gripper_width_mm = float(config.procedure.open_width_mm)
        self.closure: Closure | None = None
        self._press: PressGeometry | None = None
        self.closure_frames = 0  # tactile frames since the closure started
        self.iteration_index = -1
        self._acks: set[str] = set()
        self.reset_iteration(0)

    # ---- per-iteration state -------------------------------------------------------------------------
    def _rng(self, stream: int) -> np.random.Generator:
        return np.random.default_rng([self.session_seed, self.garment_id, self.iteration_index, stream])

    def begin_iteration(self, iteration_index: int, device: str = "") -> None:
        """Called by every sim device's hook; the first call of a round resets the world, the others no-op."""
        if iteration_index != self.iteration_index or device in self._acks or not device:
            self.reset_iteration(iteration_index)
        if device:
            self._acks.add(device)

    def reset_iteration(self, iteration_index: int) -> None:
        self.iteration_index = int(iteration_index)
        self._acks = set()
        self.clock_s = max(self.clock_s, ITERATION_CLOCK_S * self.iteration_index)
        self._scene: Scene | None = None
        self.closure, self._press = None, None
        self._last_closure: Closure | None = None
        self.closure_frames = 0
        self.grip_rng = self._rng(STREAM_GRIP)
        self.press_rng = self._rng(STREAM_PRESS)
        self.tactile_rng = self._rng(STREAM_TACTILE)
        self.depth_rng = self._rng(STREAM_DEPTH)
        self.faults: FaultPlan = draw_faults(self.fault_probabilities, self._rng(STREAM_FAULTS))
        # the sensor drifts between the background frame (above the cloth) and the grasp: seeded per iteration
        self.drift = draw_drift(self.drift_magnitudes, self._rng(STREAM_DRIFT)) if self.drift_magnitudes.any else None
        self._frame_drift: FrameDrift | None = None
        self.readout_rng = self._rng(STREAM_READOUT)
        self.grasp_readout: GraspReadout | None = None
        gel = self._rng(STREAM_GEL)
        self.smudge: Smudge | None = None
        if gel.random() < self.smudge_probability:
            self.smudge = Smudge((float(gel.uniform(0.2, 0.9)), float(gel.uniform(0.15, 0.85))),
                                 float(gel.uniform(*SMUDGE_RADIUS_MM)), float(gel.uniform(0.05, 0.2)),
                                 float(gel.uniform(*SMUDGE_OPACITY)))
        self._reflectance: np.ndarray | None = None
        self.smudge_hidden_share = 0.0  # of the contact at the closure's full force (set when the press is made)

    @property
    def scene(self) -> Scene:
        if self._scene is None:
            self._scene = build_scene(self.garment, self._rng(STREAM_SCENE))
        return self._scene

    @property
    def sensor(self) -> SimSensor:
        if self._sensor is None:
            optics = OpticalModel(load_calibration(self.sensor_model), self.frame_width, self.frame_height)
            self._sensor = SimSensor(sensor_spec(self.sensor_index), optics)
        return self._sensor

    @property
    def sensor_id(self) -> str:
        return sim_sensor_id(self.sensor_model, self.sensor_index)

    @property
    def gel_reflectance(self) -> np.ndarray | None:
        """What a deposit on the gel lets through, per pixel of the tactile frame (None: a clean gel)."""
        if self.smudge is None:
            return None
        if self._reflectance is None:
            optics = self.sensor.optics
            self._reflectance = self.smudge.reflectance((optics.height, optics.width), optics.mm_per_px)
        return self._reflectance

    @property
    def depth_renderer(self) -> DepthRenderer:
        if self._depth_renderer is None:
            self._depth_renderer = DepthRenderer(self.K, self.T_cam_to_world, self.depth_width, self.depth_height)
        return self._depth_renderer

    # ---- arm ----------------------------------------------------------------------------------------
    def move_arm(self, target: Pose, speed_m_s: float, accel_m_s2: float) -> None:
        """Teleport the TCP to `target` and advance the clock by the move's duration (trapezoid profile)."""
        p0, p1 = self.arm_pose.as_array()[:3], target.as_array()[:3]
        distance = float(np.linalg.norm(p1 - p0))
        self.clock_s += distance / max(speed_m_s, 1e-9) + speed_m_s / max(accel_m_s2, 1e-9)
        self.arm_pose = target

    # ---- gripper ------------------------------------------------------------------------------------
    def begin_closure(self, speed_mm_s: float, force_limit_n: float) -> None:
        """Start closing at constant speed from the current width; the outcome is decided by the scene now."""
        self._settle_closure()
        outcome = decide_grip(self.scene, self.arm_pose, self.gripper_width_mm, force_limit_n, self.grip_rng)
        spec, rng = self.readout, self.readout_rng
        speed = float(speed_mm_s) * float(np.clip(1.0 + rng.normal(0.0, spec.speed_jitter), 0.7, 1.3))
        margin = float(max(1.0 + rng.normal(0.0, spec.approach_margin_sd_mm), 0.2))
        self.closure = Closure(self.clock_s, self.gripper_width_mm, speed, float(force_limit_n), outcome,
                               approach_speed_mm_s=self.approach_speed_mm_s, approach_margin_mm=margin)
        self.grasp_readout = GraspReadout.draw(spec, self.force_gain, rng)
        self._press = None
        self.smudge_hidden_share = 0.0
        self.closure_frames = 0

    def gripper_reading(self) -> GripperReading:
        """What the gripper reports: the closure's true state through this grasp's readout errors."""
        if self.closure is None or self.grasp_readout is None:
            return GripperReading(self.gripper_width_mm, 0.0, False, False, self.clock_s)
        width, force, moving, blocked = self.closure.state_at(self.clock_s)
        readout = self.grasp_readout
        return GripperReading(readout.width_mm(width, force), readout.force_n(force), moving, blocked, self.clock_s)

    def _settle_closure(self) -> None:
        if self.closure is not None:
            self.gripper_width_mm = self.closure.state_at(self.clock_s)[0]
            self._last_closure = self.closure
            self.closure = None
            self._press = None

    def open_gripper(self, width_mm: float, speed_mm_s: float | None = None) -> None:
        """End any closure and move the fingers to `width_mm` (advancing the clock if a speed is given)."""
        self._settle_closure()
        if speed_mm_s:
            self.clock_s += abs(width_mm - self.gripper_width_mm) / speed_mm_s
        self.gripper_width_mm = float(width_mm)

    def stop_gripper(self) -> None:
        self._settle_closure()

    # ---- sensors ------------------------------------------------------------------------------------
    def tactile_frame(self, extra_periods: int = 0) -> tuple[np.ndarray, float]:
        """Advance one frame period (plus any lost ones) and render the closure state at that instant."""
        step_s = frame_period_s(self.readout, self.fps, self.tactile_rng) + extra_periods / self.fps
        self.clock_s += step_s
        if self.closure is not None:
            self.closure_frames += max(int(round(step_s * self.fps)), 1)
        return self.render_tactile(), self.clock_s

    def render_tactile(self) -> np.ndarray:
        """The frame now; during a closure with the iteration's drift on it (the background came before)."""
        if self.closure is None:
            return self.sensor.blank(self.tactile_rng, self.gel_reflectance)
        frame = self._render_closure()
        if self.drift is None:
            return frame
        if self._frame_drift is None:
            self._frame_drift = FrameDrift(self.drift, frame.shape[:2])
        return self._frame_drift.apply(frame)

    def _render_closure(self) -> np.ndarray:
        sensor, reflectance = self.sensor, self.gel_reflectance
        if self.closure.outcome.kind == "miss":
            return sensor.blank(self.tactile_rng, reflectance)
        _, force, _, _ = self.closure.state_at(self.clock_s)
        if force <= 0.0:
            return sensor.blank(self.tactile_rng, reflectance)
        share = self.closure.outcome.gel_force_share  # the rest goes through the fingertips' edge
        if self._press is None:
            self._press = build_press(self.garment, self.closure.outcome, sensor.optics.dome_mm,
                                      sensor.optics.mm_per_px, self.press_rng, self.smudge)
            if self.smudge is not None:
                full_contact = self._press.indentation(self.closure.force_limit_n * share) > 0.0
                self.smudge_hidden_share = self.smudge.hidden_share(full_contact, sensor.optics.mm_per_px)
        press = self._press
        gel_force = force * share
        shear_mm = press.shear_gain_mm * gel_force / max(self.closure.force_limit_n, 1e-6)
        return sensor.render(press.indentation(gel_force), press.shear_dir, shear_mm, self.tactile_rng, reflectance)

    def ground_truth(self) -> dict[str, object]:
        """What the current iteration's grip really was (stored as `x_sim_*` attributes; never learned from)."""
        out: dict[str, object] = {"sim_smudge": self.smudge is not None}
        closure = self.closure or self._last_closure
        if closure is None:
            return out
        o = closure.outcome
        quality = o.quality
        if self.smudge is not None:
            out["sim_smudge_hidden_share"] = round(self.smudge_hidden_share, 4)
        if quality and self.smudge is not None and self.smudge_hidden_share >= SMUDGE_HIDES_SHARE:
            quality = "smudge" if quality == "good" else quality + "+smudge"
        out.update({"sim_grip": o.kind, "sim_grip_quality": quality, "sim_coverage": round(o.coverage, 4),
                    "sim_seam": o.seam is not None, "sim_gel_force_share": round(o.gel_force_share, 4),
                    "sim_creep_mm": round(o.creep_mm, 4), "sim_close_speed_mm_s": round(closure.speed_mm_s, 4)})
        return out

    def depth_image(self) -> np.ndarray:
        return self.depth_renderer.render(self.scene, self.depth_rng)

    def rgb_image(self) -> np.ndarray | None:
        """The colour view registered to the depth image, where the rig file asks for it (devices.depth.rgb)."""
        if not self.depth_rgb:
            return None
        return render_rgb(self.depth_renderer, self.scene, self.garment_rgb, self._rng(STREAM_RGB))

    def describe(self) -> dict[str, object]:
        g = self.garment
        return {"garment_id": g.garment_id, "textile": g.textile, "sensor": self.sensor_id,
                "iteration": self.iteration_index, "clock_s": round(self.clock_s, 3),
                "thickness_mm": round(g.thickness_mm, 3), "texture": g.texture.family,
                "calibration": f"{self.sensor_model} ({load_calibration(self.sensor_model).source})",
                "yaw_deg": round(math.degrees(self.arm_pose.yaw_rad), 1)}
