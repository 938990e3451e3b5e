"""One dataset trial folder → one IterationRecord, through the collection code's own perception functions.

The depth patch is computed exactly as for collected data: `D_W` on a table grid around the grip point
(`perception.world_frame.depth_to_world_grid`), then the 11 cm patch (`perception.patch.crop_patch`), so a
model cannot tell imported patches from recorded ones by how they were made. The dataset did not record the
gripper's width or force: those arrays are NaN and the record's attrs say so. Its success flag is the
dataset's `status` (1 = success; -1 = the cloth slipped after the grasp → contact False, outcome
"slipped"); `contact_score` is the collection code's contact measure on the video, for reference.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from datetime import datetime, timedelta, timezone
from pathlib import Path

import cv2
import numpy as np

from clothcli.errors import RecordingError
from clothcli.importers.icra18.kinect import KinectFileError, load_kinect
from clothcli.importers.icra18.metadata import STATUS_SUCCESS, TrialEntry
from clothcli.importers.icra18.source import BACKGROUND_NAME, KINECT_PREFIX, VIDEO_NAME
from clothcli.perception.contact import judge_contact, stored_verdict
from clothcli.perception.patch import PATCH_PIXELS, PATCH_SIZE_M, crop_patch
from clothcli.perception.world_frame import GridSpec, depth_to_world_grid
from clothcli.store.recording import IterationRecord
from clothcli.store.video import decode_video_rgb

DATASET_FPS = 30.0
RIG_NAME = "icra18"
SENSOR_ID = "icra18-gelsight"  # the dataset does not say which of its 5 elastomers made a video
GRID_HALF_SIDE_M = 0.10  # D_W is gridded on a square this far around the grip point: the patch plus margin
SOURCE = "icra18"
# FFmpeg's own complaints about a corrupt mp4 ("moov atom not found") would interleave with the progress bar;
# the importer reports such a trial itself, in its table
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")


class TrialError(ValueError):
    """This trial cannot be imported; the message says why (reported, the import goes on)."""


@dataclass(frozen=True)
class TrialIdentity:
    garment_id: int
    session_id: str
    entry: TrialEntry


def read_video(path: Path) -> np.ndarray:
    """Every frame of an mp4 as RGB uint8 (T, H, W, 3); a file that decodes short of its header is refused."""
    if not path.is_file():
        raise TrialError(f"{path.name} is missing")
    try:
        frames, declared = decode_video_rgb(path)
    except RecordingError as exc:
        raise TrialError(str(exc)) from None
    if declared > 0 and len(frames) < declared:
        raise TrialError(f"{path.name} is truncated: {len(frames)} of {declared} frames decode")
    return frames


def read_background(path: Path, frame_shape: tuple[int, ...]) -> np.ndarray:
    if not path.is_file():
        raise TrialError(f"{path.name} is missing")
    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if bgr is None:
        raise TrialError(f"{path.name} is not a readable image")
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    if rgb.shape != tuple(frame_shape):
        raise TrialError(f"{path.name} is {rgb.shape[1]}x{rgb.shape[0]} but the video is "
                         f"{frame_shape[1]}x{frame_shape[0]}")
    return rgb


def find_kinect_file(folder: Path) -> Path:
    found = sorted(folder.glob(f"{KINECT_PREFIX}*.npz"))
    if not found:
        raise TrialError(f"no {KINECT_PREFIX}*.npz in the trial folder")
    return found[0]


_STAMP_FORMATS = ("%Y%m%d%H%M%S", "%Y-%m-%d-%H-%M-%S", "%Y%m%d_%H%M%S", "%Y-%m-%d_%H-%M-%S", "%Y%m%dT%H%M%S")


def timestamp_from_name(name: str) -> datetime | None:
    """`KinectFixed_<cloth>_<grasp>_<timestamp>.npz` → UTC time, for epoch seconds / ms or a date stamp."""
    parts = Path(name).stem.split("_", 3)
    if len(parts) < 4:
        return None
    stamp = parts[3]
    if re.fullmatch(r"\d+(\.\d+)?", stamp):
        value = float(stamp)
        for scale in (1.0, 1e3, 1e6, 1e9):  # s, ms, us, ns since the epoch, 2001..2286
            if 1e9 <= value / scale < 1e10:
                return datetime.fromtimestamp(value / scale, timezone.utc)
    for fmt in _STAMP_FORMATS:
        try:
            return datetime.strptime(stamp, fmt).replace(tzinfo=timezone.utc)
        except ValueError:
            continue
    return None


def depth_patch(depth_m: np.ndarray, K: np.ndarray, T: np.ndarray, grip_xy_m: np.ndarray,
                pixels: int = PATCH_PIXELS) -> np.ndarray:
    """The 11 cm patch of D_W around the grip point, on a grid just large enough to hold it."""
    x, y = float(grip_xy_m[0]), float(grip_xy_m[1])
    spec = GridSpec((x - GRID_HALF_SIDE_M, x + GRID_HALF_SIDE_M), (y - GRID_HALF_SIDE_M, y + GRID_HALF_SIDE_M))
    grid = depth_to_world_grid(depth_m, K, T, spec)
    return crop_patch(grid, (x, y), size_m=PATCH_SIZE_M, pixels=pixels)


def convert_trial(folder: Path, who: TrialIdentity) -> IterationRecord:
    """Read one trial folder; TrialError (with the reason) for anything missing or unreadable."""
    if not folder.is_dir():
        raise TrialError("trial folder is missing")
    frames = read_video(folder / VIDEO_NAME)
    background = read_background(folder / BACKGROUND_NAME, frames.shape[1:])
    kinect_path = find_kinect_file(folder)
    try:
        cap = load_kinect(str(kinect_path))
    except KinectFileError as exc:
        raise TrialError(f"{kinect_path.name}: {exc}") from None
    grip = cap.grip_points_m[0]
    patch = depth_patch(cap.depth_m, cap.K, cap.T_cam_to_world, grip[:2])
    verdict = judge_contact(frames, background)
    n = frames.shape[0]
    started = timestamp_from_name(kinect_path.name)
    success = who.entry.status == STATUS_SUCCESS
    nan = np.full(n, np.nan, np.float32)
    attrs = {
        "source": SOURCE,
        "cloth_index": who.entry.cloth,
        "trial_index": who.entry.trial,
        "status": who.entry.status,
        "split": who.entry.split,
        "kinect_file": kinect_path.name,
        "gripper": "width and force not recorded by the dataset: NaN",
        "timestamp": "from the Kinect file name" if started else "unknown: import time",
        **{f"kinect_{k}": v for k, v in cap.notes.items()},
    }
    if started is None:
        started = datetime.now(timezone.utc)
    return IterationRecord(
        garment_id=who.garment_id, session_id=who.session_id, iteration_index=who.entry.trial,
        rig_name=RIG_NAME, sensor_id=SENSOR_ID, frames_rgb=frames,
        frame_time_s=np.arange(n, dtype=np.float64) / DATASET_FPS,
        gripper_width_mm=nan, gripper_force_n=nan.copy(), background_rgb=background,
        depth_patch_m=patch, depth_patch_size_m=PATCH_SIZE_M, grip_point_m=np.asarray(grip, np.float64),
        gripper_yaw_rad=cap.yaw_rad, camera_K=cap.K, camera_T_cam_to_world=cap.T_cam_to_world,
        contact=success, contact_score=verdict.score, outcome="contact" if success else "slipped",
        started_at=started.isoformat(timespec="milliseconds"),
        finished_at=(started + timedelta(seconds=n / DATASET_FPS)).isoformat(timespec="milliseconds"),
        fps=DATASET_FPS, candidates_m=cap.grip_points_m.astype(np.float32), depth_image_m=cap.depth_m,
        attrs=attrs, **stored_verdict(verdict),
    )
