"""A depth camera that replays recorded frames: offline runs, tests, and `rig check` without a camera.

A recording is a folder of frames, sorted by name: 16-bit PNG in millimetres (what the Kinect 2 and the
RealSense deliver; 0 = no reading) or `.npy` float arrays in metres (NaN or <= 0 = no reading), plus the
camera that took them — `camera.yaml` (or `camera.json`) beside the frames with `K` (3x3, pixels),
`T_cam_to_world` (4x4, metres) and optionally `depth_unit_m` (PNG units, default 0.001). The rig file may
give `K` / `T_cam_to_world` instead; giving both is refused rather than silently picking one.

`latest: true` turns a replay into a live camera fed by an external recorder: each read takes the newest
frame in the folder and refuses one older than `max_age_s`. That is how the paper's Kinect 2 reaches
clothcli: iai_kinect2's bridge (ROS) saves its 512x424 depth images into the folder (no Kinect driver here);
the recorder should write each file under a temporary name and rename it, so no half-written frame is read.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from clothcli.errors import DeviceError, RigConfigError
from clothcli.rig.config import parse_intrinsics, parse_rigid_transform
from clothcli.rig.device import DeviceDriver
from clothcli.rig.driver_config import INTRINSICS, RIGID, ConfigFieldError, setting
from clothcli.rig.protocols import DepthFrame, DeviceInfo
from clothcli.rig.registry import RigContext, register

FRAME_SUFFIXES = (".png", ".npy")
CAMERA_FILES = ("camera.yaml", "camera.yml", "camera.json")
DEFAULT_DEPTH_UNIT_M = 0.001


@dataclass(frozen=True)
class CameraModel:
    K: np.ndarray  # (3, 3) pixels
    T_cam_to_world: np.ndarray  # (4, 4) metres
    depth_unit_m: float = DEFAULT_DEPTH_UNIT_M  # metres per PNG count


def read_camera_file(path: Path) -> CameraModel:
    where = f"camera file {path}"
    try:
        text = path.read_text(encoding="utf-8")
        doc = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise RigConfigError(f"{where}: unreadable ({exc.__class__.__name__})") from None
    if not isinstance(doc, dict) or "K" not in doc or "T_cam_to_world" not in doc:
        raise RigConfigError(f"{where}: needs fields 'K' (3x3 pixels) and 'T_cam_to_world' (4x4 metres)")
    unit = doc.get("depth_unit_m", DEFAULT_DEPTH_UNIT_M)
    if isinstance(unit, bool) or not isinstance(unit, (int, float)) or not unit > 0:
        raise RigConfigError(f"{where}: depth_unit_m: expected a number > 0, got {unit!r}")
    return CameraModel(parse_intrinsics(doc["K"], f"{where}: K"),
                       parse_rigid_transform(doc["T_cam_to_world"], f"{where}: T_cam_to_world"), float(unit))


def write_camera_file(folder: Path, K: np.ndarray, T_cam_to_world: np.ndarray,
                      depth_unit_m: float = DEFAULT_DEPTH_UNIT_M) -> Path:
    path = Path(folder) / "camera.yaml"
    doc = {"K": np.asarray(K).tolist(), "T_cam_to_world": np.asarray(T_cam_to_world).tolist(),
           "depth_unit_m": depth_unit_m}
    path.write_text("# intrinsics K (pixels), camera-to-world transform (metres), PNG depth unit (m)\n"
                    + yaml.safe_dump(doc, sort_keys=False), encoding="utf-8")
    return path


def write_depth_png(path: Path, depth_m: np.ndarray, depth_unit_m: float = DEFAULT_DEPTH_UNIT_M) -> None:
    """Depth in metres → 16-bit PNG in depth units; NaN (no reading) becomes 0."""
    counts = np.where(np.isfinite(depth_m), np.rint(np.nan_to_num(depth_m) / depth_unit_m), 0)
    if counts.max(initial=0) > np.iinfo(np.uint16).max or counts.min(initial=0) < 0:
        raise ValueError(f"depth outside what 16-bit PNG holds at {depth_unit_m} m per count")
    if not cv2.imwrite(str(path), counts.astype(np.uint16)):
        raise OSError(f"cannot write {path}")


def depth_counts_to_m(counts: np.ndarray, depth_unit_m: float) -> np.ndarray:
    """Sensor depth counts (uint16, 0 = no reading) → float32 metres with NaN where missing."""
    depth_m = counts.astype(np.float32) * np.float32(depth_unit_m)
    depth_m[counts == 0] = np.nan
    return depth_m


def load_depth_frame(path: Path, depth_unit_m: float) -> np.ndarray:
    if path.suffix == ".npy":
        try:
            array = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise DeviceError(f"replay depth frame {path}: unreadable ({exc})") from None
        if array.ndim != 2 or not np.issubdtype(array.dtype, np.floating):
            raise DeviceError(f"replay depth frame {path}: expected a 2-D float array in metres, "
                              f"got {array.dtype} {array.shape}")
        depth_m = array.astype(np.float32)
        depth_m[~np.isfinite(depth_m) | (depth_m <= 0)] = np.nan
        return depth_m
    counts = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if counts is None or counts.ndim != 2 or counts.dtype != np.uint16:
        got = "unreadable" if counts is None else f"{counts.dtype} {counts.shape}"
        raise DeviceError(f"replay depth frame {path}: expected a single-channel 16-bit PNG, got {got}")
    return depth_counts_to_m(counts, depth_unit_m)


@dataclass(frozen=True)
class ReplayConfig:
    """Recorded depth frames (16-bit PNG in mm, or .npy in m) replayed, or a folder a recorder keeps writing."""

    frames: Path = setting(doc="the folder of frames, relative to the rig file", example="kinect2/depth")
    camera: Path | None = setting(None, doc="camera file with K and T_cam_to_world (default: the one beside "
                                  "the frames)", example="camera.yaml")
    K: np.ndarray | None = setting(None, unit="px", doc="intrinsics [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], "
                                   "instead of a camera file", matrix=INTRINSICS)
    T_cam_to_world: np.ndarray | None = setting(None, unit="m", doc="camera to world, with K", matrix=RIGID)
    depth_unit_m: float = setting(DEFAULT_DEPTH_UNIT_M, unit="m", doc="metres per PNG count, with K (a camera "
                                  "file gives its own)", positive=True)
    loop: bool = setting(True, doc="start again after the last frame")
    latest: bool = setting(False, doc="follow a recorder: each read takes the newest frame")
    max_age_s: float = setting(2.0, unit="s", doc="with latest: refuse a newest frame older than this",
                               positive=True)

    def validate(self) -> None:
        if not self.frames.is_dir():
            raise ConfigFieldError("frames", f"no such folder {self.frames}")
        if self.camera is not None and (self.K is not None or self.T_cam_to_world is not None):
            raise ConfigFieldError("camera", "give either a camera file or K / T_cam_to_world, not both")
        for given, other in (("K", "T_cam_to_world"), ("T_cam_to_world", "K")):
            if getattr(self, given) is not None and getattr(self, other) is None:
                raise ConfigFieldError(other, f"missing (driver 'replay' needs it with {given})")


class ReplayDepthCamera(DeviceDriver):
    """DepthCamera over a folder of recorded frames; loops unless `loop: false`."""

    def __init__(self, config: ReplayConfig, camera: CameraModel):
        super().__init__(config)
        self.folder, self.camera = config.frames, camera
        self.live = config.latest  # a replay is paced by nothing; a followed recorder is a live camera
        self._files: list[Path] | None = None  # the frames, while connected
        self._index = 0
        self._t0 = 0.0
        self._shape: tuple[int, int] | None = None

    def _scan(self) -> list[Path]:
        return sorted(p for p in self.folder.iterdir() if p.suffix.lower() in FRAME_SUFFIXES)

    where_format, link_attribute = "replay depth", "_files"

    def _open(self) -> None:
        if not self.folder.is_dir():
            raise DeviceError(f"replay depth: no such folder {self.folder}")
        files = self._scan()
        if not files:
            raise DeviceError(f"replay depth: {self.folder} holds no .png or .npy depth frames")
        self._files = files
        self._index, self._t0, self._shape = 0, time.monotonic(), None

    def _drop(self) -> None:
        self._files = None

    def read(self) -> DepthFrame:
        if self._files is None:
            raise self.not_connected()
        path = self._newest() if self.latest else self._next()
        return self._finish(path, load_depth_frame(path, self.camera.depth_unit_m))

    def _next(self) -> Path:
        if self._index >= len(self._files):
            if not self.loop:
                raise DeviceError(f"replay depth: all {len(self._files)} frames of {self.folder} replayed")
            self._index = 0
        self._index += 1
        return self._files[self._index - 1]

    def _newest(self) -> Path:
        files = self._scan()
        if not files:
            raise DeviceError(f"replay depth: {self.folder} holds no depth frames any more")
        newest = max(files, key=lambda p: p.stat().st_mtime)
        age_s = time.time() - newest.stat().st_mtime
        if age_s > self.max_age_s:
            raise DeviceError(f"replay depth: the newest frame in {self.folder} is {age_s:.1f} s old "
                              f"(max {self.max_age_s:g} s); is the recorder running?")
        return newest

    def _finish(self, path: Path, depth_m: np.ndarray) -> DepthFrame:
        if self._shape is None:
            self._shape = depth_m.shape
        elif depth_m.shape != self._shape:
            raise DeviceError(f"replay depth frame {path}: {depth_m.shape} differs from the first frame's "
                              f"{self._shape}")
        return DepthFrame(depth_m=depth_m, K=self.camera.K.copy(), T_cam_to_world=self.camera.T_cam_to_world.copy(),
                          rgb=None, time_s=time.monotonic() - self._t0)

    def info(self) -> DeviceInfo:
        return DeviceInfo(kind="depth", driver="replay", model="recorded depth frames", version="",
                          details={"folder": str(self.folder), "frames": len(self._files or []),
                                   "depth_unit_m": self.camera.depth_unit_m})


def camera_for(config: ReplayConfig) -> CameraModel:
    """The camera that took the frames: a camera file named in the rig file, K / T in the rig file, or the
    camera file beside the frames (two of these at once are refused rather than one silently picked)."""
    beside = next((config.frames / name for name in CAMERA_FILES if (config.frames / name).is_file()), None)
    if config.camera is not None:
        return read_camera_file(config.camera)
    if config.K is not None:
        if beside is not None:
            raise ConfigFieldError("K", f"the rig file gives K / T_cam_to_world and {beside} does too; keep one")
        return CameraModel(config.K, config.T_cam_to_world, config.depth_unit_m)
    if beside is None:
        raise ConfigFieldError("frames", f"no camera.yaml / camera.json beside the frames in {config.frames}, and "
                                         "no K / T_cam_to_world in the rig file")
    return read_camera_file(beside)


@register("depth", "replay", ReplayConfig)
def build_replay_depth(config: ReplayConfig, context: RigContext) -> ReplayDepthCamera:
    return ReplayDepthCamera(config, camera_for(config))
