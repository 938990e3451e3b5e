"""One gripping iteration (the paper, Sec. III-C), from the depth image to a complete IterationRecord.

depth frame → D_W → wrinkle candidates → the policy's choice → move above the point at the safe height,
gripper perpendicular to the wrinkle → descend slowly to below the wrinkle top → close at constant slow
speed to the force threshold, one GelSight frame + gripper width/force per step → release, lift →
contact verdict. Every motion goes through the rig's SafeArm / SafeGripper; targets are checked here
first as well, so a candidate whose poses the safety gate would refuse is skipped, not a crash.

A device error mid-iteration is not fatal: the gripper is opened, the arm retracted, a device that
dropped out is reopened, and the iteration comes back as a record with outcome "fault" and whatever
frames it had. Nothing here writes files; the session loop does.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from clothcli.collect.onset import ContactOnset
from clothcli.collect.policies import GripPolicy
from clothcli.errors import DeviceError, SafetyError
from clothcli.perception.candidates import CandidateParams, Candidates, wrinkle_candidates
from clothcli.perception.contact import judge_contact, stored_verdict
from clothcli.perception.patch import PATCH_PIXELS, PATCH_SIZE_M, crop_patch
from clothcli.perception.world_frame import DEFAULT_RESOLUTION_MM, GridSpec, WorldGrid, depth_to_world_grid
from clothcli.rig.config import RigConfig
from clothcli.rig.protocols import DepthFrame, Pose
from clothcli.rig.registry import Rig
from clothcli.rig.safety import check_arm_move
from clothcli.store.catalog import utc_now
from clothcli.store.recording import IterationRecord

OUTCOMES = ("contact", "no_contact", "slipped", "fault")


@dataclass(frozen=True)
class PerceptionSettings:
    grid_resolution_mm: float = DEFAULT_RESOLUTION_MM
    patch_size_m: float = PATCH_SIZE_M
    patch_pixels: int = PATCH_PIXELS
    reach_margin_m: float = 0.02  # candidates this close to the workspace's x-y border are not gripped
    candidates: CandidateParams = field(default_factory=CandidateParams)
    keep_depth_image: bool = True  # store the raw range image in the file (for re-running perception)
    contact_force_n: float = 0.2  # least rise of the gripper force over the free travel's that marks contact
    contact_confirm_readings: int = 2  # readings in a row above it (collect/onset.py: a ripple spike is not contact)
    pre_contact_frames: int = 4  # blank frames kept before contact (the paper's thin-cloth sequences)
    depth_retries: int = 2  # a missing depth frame is read again this often before it is a fault


@dataclass(frozen=True)
class GripTarget:
    index: int  # into the candidates
    x_m: float
    y_m: float
    top_z_m: float
    yaw_rad: float
    above: Pose  # at the safe height
    grip: Pose  # where the fingers close


@dataclass
class _Progress:
    """What the iteration has so far: a fault record keeps all of it."""

    stage: str = "start"
    depth: DepthFrame | None = None
    grid: WorldGrid | None = None
    candidates: Candidates | None = None
    target: GripTarget | None = None
    patch: np.ndarray | None = None
    background: np.ndarray | None = None
    frames: list[np.ndarray] = field(default_factory=list)
    times_s: list[float] = field(default_factory=list)
    widths_mm: list[float] = field(default_factory=list)
    forces_n: list[float] = field(default_factory=list)
    blocked: bool = False
    closure_frames: int = 0  # every frame read during the closure, kept or not
    dropped_frames: int = 0  # frames the sensor lost during the closure (gaps in its time stamps)
    depth_retries: int = 0


@dataclass(frozen=True)
class IterationContext:
    garment_id: int
    session_id: str
    sensor_id: str
    policy: GripPolicy
    settings: PerceptionSettings = field(default_factory=PerceptionSettings)


def grip_poses(config: RigConfig, x_m: float, y_m: float, top_z_m: float, yaw_rad: float) -> tuple[Pose, Pose]:
    """The pose above the point at the safe height, and the closing pose below the wrinkle top."""
    proc, ws = config.procedure, config.workspace
    grip_z = max(top_z_m - proc.descent_below_top_m, proc.min_tcp_height_m, ws.z_m[0])
    return Pose(x_m, y_m, proc.safe_height_m, yaw_rad), Pose(x_m, y_m, grip_z, yaw_rad)


def choose_target(config: RigConfig, candidates: Candidates, grid: WorldGrid, policy: GripPolicy,
                  rng: np.random.Generator) -> GripTarget | None:
    """The policy's choice among the candidates whose poses pass the safety checks; None if none does."""
    proc, ws, lim = config.procedure, config.workspace, config.limits
    remaining = np.arange(len(candidates))
    while remaining.size:
        pick = int(policy.choose(candidates.take(remaining), grid, rng))
        i = int(remaining[pick])
        x, y, z, yaw = (float(candidates.x_m[i]), float(candidates.y_m[i]), float(candidates.z_m[i]),
                        float(candidates.yaw_rad[i]))
        above, grip = grip_poses(config, x, y, z, yaw)
        try:
            check_arm_move(above, proc.approach_speed_m_s, proc.accel_m_s2, ws, lim)
            check_arm_move(grip, proc.descent_speed_m_s, proc.accel_m_s2, ws, lim)
        except SafetyError:
            remaining = np.delete(remaining, pick)
            continue
        return GripTarget(i, x, y, z, yaw, above, grip)
    return None


def perceive(frame: DepthFrame, config: RigConfig, settings: PerceptionSettings) -> tuple[WorldGrid, Candidates]:
    """D_W on the workspace grid and its wrinkle candidates inside the reachable box."""
    ws = config.workspace
    grid = depth_to_world_grid(frame.depth_m, frame.K, frame.T_cam_to_world,
                               GridSpec.from_workspace(ws, settings.grid_resolution_mm))
    cands = wrinkle_candidates(grid, (ws.x_m, ws.y_m), settings.reach_margin_m, settings.candidates)
    return grid, cands


def _keep(progress: _Progress, samples) -> None:  # noqa: ANN001 - (frame, time, width, force) tuples
    for frame, time_s, width_mm, force_n in samples:
        progress.frames.append(frame)
        progress.times_s.append(time_s)
        progress.widths_mm.append(width_mm)
        progress.forces_n.append(force_n)


def _close_and_record(rig: Rig, progress: _Progress, settings: PerceptionSettings, start_width_mm: float) -> None:
    """Close at constant speed to the force threshold, one GelSight frame and one gripper reading per step.

    The sensor streams through the whole closure, but the record keeps the frames from a few before
    contact (the gripper force risen above its free-travel level and noise, `collect/onset.py`) to the
    stop: the 10-25 frames the paper describes, whatever the free travel before the fingers meet the cloth.
    `max_frames` caps the kept frames; the whole closure is capped by the time the fingers need to close
    from `start_width_mm`.
    """
    proc = rig.config.procedure
    fps = float(getattr(rig.tactile, "fps", 30.0)) or 30.0
    closure_cap = int(math.ceil(start_width_mm / proc.close_speed_mm_s * fps)) + 30
    onset = ContactOnset(settings.contact_force_n, max(settings.contact_confirm_readings, 1))
    # the frames before the first reading of a confirmed contact, and those of its confirmation
    keep_before = max(settings.pre_contact_frames, 0) + onset.confirm - 1
    before: deque[tuple[np.ndarray, float, float, float]] = deque(maxlen=keep_before or None)
    progress.stage = "gripper closure start"
    t0 = rig.gripper.read().time_s
    rig.gripper.start_grasp(proc.close_speed_mm_s, proc.grip_force_threshold_n)
    moved = False
    last_time_s = None
    while True:
        progress.stage = "GelSight frame during closure"
        frame = rig.tactile.read()
        if last_time_s is not None:
            progress.dropped_frames += max(int(round((frame.time_s - last_time_s) * fps)) - 1, 0)
        last_time_s = frame.time_s
        progress.stage = "gripper reading during closure"
        reading = rig.gripper.read()
        progress.closure_frames += 1
        sample = (np.asarray(frame.image_rgb, np.uint8), float(frame.time_s) - t0, float(reading.width_mm),
                  float(reading.force_n))
        if onset.update(float(reading.force_n), bool(reading.blocked)):
            _keep(progress, [*before, sample])
            before.clear()
        elif keep_before > 0:
            before.append(sample)
        if reading.blocked:
            progress.blocked = True
            break
        moved = moved or reading.moving
        # stopped without holding: the fingers met (or never started: a real gripper may report the start late)
        closed = not reading.moving and (moved or progress.closure_frames >= fps)
        if closed or len(progress.frames) >= proc.max_frames or progress.closure_frames >= closure_cap:
            if not closed:
                progress.stage = "gripper stop after the frame limit"
                rig.gripper.stop()
            break
    _keep(progress, before)  # never touched: the last blank frames are the record of a miss


def _execute(rig: Rig, index: int, ctx: IterationContext, rng: np.random.Generator, progress: _Progress) -> None:
    proc = rig.config.procedure
    progress.stage = "depth frame"
    while True:
        try:
            progress.depth = rig.depth.read()
            break
        except DeviceError:  # a dropped depth frame: nothing has moved yet, ask again
            if progress.depth_retries >= ctx.settings.depth_retries:
                raise
            progress.depth_retries += 1
    progress.stage = "perception"
    progress.grid, progress.candidates = perceive(progress.depth, rig.config, ctx.settings)
    target = choose_target(rig.config, progress.candidates, progress.grid, ctx.policy, rng)
    if target is None:
        raise _NoTarget(f"no reachable wrinkle candidate in the depth image ({len(progress.candidates)} found)")
    progress.patch = crop_patch(progress.grid, (target.x_m, target.y_m), ctx.settings.patch_size_m,
                                ctx.settings.patch_pixels)
    progress.target = target
    progress.stage = "arm move above the grip point"
    rig.arm.move_linear(target.above, proc.approach_speed_m_s, proc.accel_m_s2)
    progress.stage = "GelSight background frame"
    progress.background = np.asarray(rig.tactile.read().image_rgb, np.uint8)  # nothing touches the gel up here
    progress.stage = "arm descent"
    rig.arm.move_linear(target.grip, proc.descent_speed_m_s, proc.accel_m_s2)
    _close_and_record(rig, progress, ctx.settings, proc.open_width_mm)  # opened by the last release
    progress.stage = "gripper release"
    rig.gripper.release(proc.open_width_mm, _gripper_speed(rig))
    progress.stage = "arm lift"
    rig.arm.move_linear(target.above, proc.approach_speed_m_s, proc.accel_m_s2)


class _NoTarget(Exception):
    """Perception found nothing the arm may grip; the iteration is recorded as a fault, the devices are fine."""


def _gripper_speed(rig: Rig) -> float:
    """Opening moves are quick, but never over the rig's gripper speed limit."""
    return min(100.0, rig.config.limits.max_gripper_speed_mm_s)


def recover(rig: Rig, failed_stage: str = "") -> list[str]:
    """After a fault (and before a session): stop and open the gripper, retract the arm straight up to the
    safe height, reopen a sensor that dropped out.

    Each step is tried on its own; what failed is returned (for the record), nothing is raised.
    """
    proc, ws = rig.config.procedure, rig.config.workspace
    problems: list[str] = []

    def attempt(what: str, action) -> None:  # noqa: ANN001 - a local callable
        try:
            action()
        except Exception as exc:  # noqa: BLE001 - recovery must go on whatever a device does
            problems.append(f"{what}: {exc}")

    attempt("gripper stop", rig.gripper.stop)
    attempt("gripper open", lambda: rig.gripper.release(proc.open_width_mm, _gripper_speed(rig)))

    def retract() -> None:
        pose = rig.arm.tcp_pose()
        x = min(max(pose.x_m, ws.x_m[0]), ws.x_m[1])
        y = min(max(pose.y_m, ws.y_m[0]), ws.y_m[1])
        rig.arm.move_linear(Pose(x, y, proc.safe_height_m, pose.yaw_rad), proc.approach_speed_m_s, proc.accel_m_s2)

    attempt("arm retract", retract)
    for device, words in ((rig.tactile, "GelSight"), (rig.depth, "depth")):
        if words in failed_stage:
            attempt(f"{words} reconnect", lambda d=device: (d.disconnect(), d.connect()))
    return problems


def _tactile_shape(rig: Rig, progress: _Progress) -> tuple[int, int]:
    if progress.frames:
        return progress.frames[0].shape[:2]
    if progress.background is not None:
        return progress.background.shape[:2]
    params = rig.config.devices["tactile"].params
    return int(params.get("height", 480)), int(params.get("width", 640))


def _record(rig: Rig, index: int, ctx: IterationContext, progress: _Progress, started_at: str,
            fault_reason: str) -> IterationRecord:
    settings = ctx.settings
    height, width = _tactile_shape(rig, progress)
    frames = np.stack(progress.frames) if progress.frames else np.zeros((0, height, width, 3), np.uint8)
    background = progress.background if progress.background is not None else np.zeros((height, width, 3), np.uint8)
    verdict = judge_contact(frames, background) if progress.background is not None else None
    contact = bool(verdict.contact) if verdict is not None and not fault_reason else False
    if fault_reason:
        outcome = "fault"
    elif contact:
        outcome = "contact" if progress.blocked else "slipped"
    else:
        outcome = "no_contact"
    target = progress.target
    depth = progress.depth
    patch = progress.patch if progress.patch is not None else np.full(
        (settings.patch_pixels, settings.patch_pixels), np.nan, np.float32)
    attrs: dict[str, object] = {"policy": ctx.policy.name, "grid_resolution_mm": settings.grid_resolution_mm}
    if verdict is not None and verdict.max_contact_index >= 0:
        attrs["max_contact_index"] = int(verdict.max_contact_index)
    if target is not None:
        attrs["candidate_index"] = target.index
        attrs["wrinkle_top_z_m"] = target.top_z_m
    attrs["closure_frames"] = progress.closure_frames
    attrs["dropped_frames"] = progress.dropped_frames
    attrs["depth_retries"] = progress.depth_retries
    truth = getattr(rig.context.shared.get("world"), "ground_truth", None)  # a simulated rig's grip, for reports
    if callable(truth):
        attrs.update(truth())
    return IterationRecord(
        garment_id=ctx.garment_id, session_id=ctx.session_id, iteration_index=index,
        rig_name=rig.config.name, sensor_id=ctx.sensor_id, frames_rgb=frames,
        frame_time_s=np.asarray(progress.times_s, np.float64),
        gripper_width_mm=np.asarray(progress.widths_mm, np.float32),
        gripper_force_n=np.asarray(progress.forces_n, np.float32),
        background_rgb=background, depth_patch_m=np.asarray(patch, np.float32),
        depth_patch_size_m=settings.patch_size_m,
        grip_point_m=np.array([target.x_m, target.y_m, target.top_z_m]) if target else np.full(3, np.nan),
        gripper_yaw_rad=target.yaw_rad if target else math.nan,
        camera_K=np.asarray(depth.K, np.float64) if depth is not None else np.full((3, 3), np.nan),
        camera_T_cam_to_world=(np.asarray(depth.T_cam_to_world, np.float64) if depth is not None
                               else np.full((4, 4), np.nan)),
        contact=contact, contact_score=float(verdict.score) if verdict is not None else 0.0,
        outcome=outcome, started_at=started_at, finished_at=utc_now(),
        fps=float(getattr(rig.tactile, "fps", 30.0)), fault_reason=fault_reason,
        candidates_m=progress.candidates.points_m().astype(np.float32) if progress.candidates is not None else None,
        depth_image_m=(np.asarray(depth.depth_m, np.float32) if depth is not None and settings.keep_depth_image
                       else None),
        descent_z_m=target.grip.z_m if target else math.nan,
        attrs=attrs,
        **stored_verdict(verdict),
    )


def run_iteration(rig: Rig, index: int, ctx: IterationContext, rng: np.random.Generator) -> IterationRecord:
    """Grip once and return the iteration's record (outcome "fault" with `fault_reason` after a device error).

    The caller has called `rig.begin_iteration(index)`. A KeyboardInterrupt mid-motion still opens the
    gripper and retracts before it propagates.
    """
    started_at = utc_now()
    progress = _Progress()
    try:
        _execute(rig, index, ctx, rng, progress)
    except (DeviceError, SafetyError) as exc:
        problems = recover(rig, progress.stage)
        reason = f"{progress.stage}: {exc}"
        if problems:
            reason += " (recovery: " + "; ".join(problems) + ")"
        return _record(rig, index, ctx, progress, started_at, reason)
    except _NoTarget as exc:
        return _record(rig, index, ctx, progress, started_at, str(exc))
    except KeyboardInterrupt:
        recover(rig, progress.stage)
        raise
    return _record(rig, index, ctx, progress, started_at, "")
