"""An Intel RealSense depth camera through pyrealsense2 (optional extra: pip install 'clothcli[realsense]').

Intrinsics and the depth scale come from the device (never from the rig file, which cannot know the unit's
factory calibration); only where the camera sits, `T_cam_to_world`, comes from the rig file. Colour, when
asked for, is aligned to the depth image. pyrealsense2 is imported when the rig is built, so a rig file
naming this driver without the extra installed is refused with one line naming the extra.

Tested here: the missing-extra refusal, the conversion of intrinsics and z16 counts, and (where
pyrealsense2 is importable) the "no camera connected" error. NOT tested without a camera: streaming,
the depth scale and intrinsics of a real unit, colour alignment.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from clothcli.errors import DeviceError, RigConfigError
from clothcli.rig.config import DeviceSpec
from clothcli.rig.params import DeviceParams
from clothcli.rig.protocols import DepthFrame, DeviceInfo
from clothcli.rig.registry import RigContext, register
from clothcli.rig.replay import depth_counts_to_m

MISSING_EXTRA = "devices.depth: driver 'realsense' needs the optional extra: pip install 'clothcli[realsense]'"


@dataclass(frozen=True)
class RealSenseConfig:
    T_cam_to_world: np.ndarray  # (4, 4) metres, from the extrinsic calibration
    serial: str | None = None  # which camera, when several are plugged in
    width: int = 640  # depth stream, pixels
    height: int = 480
    fps: int = 30  # frames per second
    rgb: bool = False  # also stream colour, aligned to depth
    warmup_frames: int = 15  # discarded after start (auto exposure)
    timeout_s: float = 2.0  # longest wait for one frame


def intrinsics_to_K(intrinsics: Any) -> np.ndarray:
    """rs.intrinsics (fx, fy, ppx, ppy, pixels) → 3x3 camera matrix."""
    return np.array([[intrinsics.fx, 0.0, intrinsics.ppx], [0.0, intrinsics.fy, intrinsics.ppy], [0.0, 0.0, 1.0]])


class RealSenseCamera:
    def __init__(self, config: RealSenseConfig, rs_module: Any):
        self.config, self.rs = config, rs_module
        self._pipeline: Any = None
        self._align: Any = None
        self.K: np.ndarray | None = None
        self.depth_scale_m = 0.0
        self._device_info: dict[str, str] = {}
        self._t0 = 0.0

    def connect(self) -> None:
        if self._pipeline is not None:
            return
        rs, cfg = self.rs, self.config
        devices = list(rs.context().query_devices())
        if not devices:
            raise DeviceError("RealSense: no camera connected (check the USB 3 cable and `rs-enumerate-devices`)")
        config = rs.config()
        if cfg.serial:
            config.enable_device(cfg.serial)
        config.enable_stream(rs.stream.depth, cfg.width, cfg.height, rs.format.z16, cfg.fps)
        if cfg.rgb:
            config.enable_stream(rs.stream.color, cfg.width, cfg.height, rs.format.rgb8, cfg.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise DeviceError(f"RealSense {cfg.serial or ''}: cannot start {cfg.width}x{cfg.height} depth at "
                              f"{cfg.fps} fps ({exc})") from None
        self._pipeline = pipeline
        try:
            device = profile.get_device()
            self.depth_scale_m = float(device.first_depth_sensor().get_depth_scale())
            stream = profile.get_stream(rs.stream.depth).as_video_stream_profile()
            self.K = intrinsics_to_K(stream.get_intrinsics())
            self._device_info = {key: device.get_info(getattr(rs.camera_info, key))
                                 for key in ("name", "serial_number", "firmware_version")
                                 if device.supports(getattr(rs.camera_info, key))}
            self._align = rs.align(rs.stream.depth) if cfg.rgb else None
            for _ in range(cfg.warmup_frames):
                self._frames()
            self._t0 = time.monotonic()
        except BaseException:
            self.disconnect()
            raise

    def _frames(self) -> Any:
        try:
            frames = self._pipeline.wait_for_frames(int(self.config.timeout_s * 1000))
        except RuntimeError as exc:
            raise DeviceError(f"RealSense: no frame within {self.config.timeout_s:g} s ({exc})") from None
        return self._align.process(frames) if self._align is not None else frames

    def read(self) -> DepthFrame:
        if self._pipeline is None:
            raise DeviceError("RealSense: not connected")
        frames = self._frames()
        depth = frames.get_depth_frame()
        counts = np.asanyarray(depth.get_data()).copy()
        rgb = None
        if self.config.rgb:
            color = frames.get_color_frame()
            rgb = np.asanyarray(color.get_data()).copy() if color else None
        return DepthFrame(depth_m=depth_counts_to_m(counts, self.depth_scale_m), K=self.K.copy(),
                          T_cam_to_world=self.config.T_cam_to_world.copy(), rgb=rgb,
                          time_s=time.monotonic() - self._t0)

    def disconnect(self) -> None:
        pipeline, self._pipeline = self._pipeline, None
        if pipeline is not None:
            try:
                pipeline.stop()
            except RuntimeError:
                pass  # never started or already stopped

    def info(self) -> DeviceInfo:
        info = self._device_info
        return DeviceInfo(kind="depth", driver="realsense", model=info.get("name", "Intel RealSense"),
                          version=f"firmware {info['firmware_version']}" if "firmware_version" in info else "",
                          details={"serial": info.get("serial_number", self.config.serial or ""),
                                   "depth_scale_m": self.depth_scale_m,
                                   "size": f"{self.config.width}x{self.config.height}", "fps": self.config.fps})

    def __enter__(self) -> RealSenseCamera:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


def parse_realsense_config(spec: DeviceSpec, rig_path: str) -> RealSenseConfig:
    params = DeviceParams(spec, rig_path, ("T_cam_to_world", "serial", "width", "height", "fps", "rgb",
                                           "warmup_frames", "timeout_s"))
    serial = spec.params.get("serial")
    if serial is not None and not isinstance(serial, (str, int)):
        raise params.error("serial", f"expected the camera's serial number, got {serial!r}")
    return RealSenseConfig(
        T_cam_to_world=params.rigid_transform("T_cam_to_world"),
        serial=str(serial) if serial is not None else None,
        width=params.integer("width", 640, minimum=1),
        height=params.integer("height", 480, minimum=1),
        fps=params.integer("fps", 30, minimum=1),
        rgb=params.flag("rgb", False),
        warmup_frames=params.integer("warmup_frames", 15, minimum=0),
        timeout_s=params.number("timeout_s", 2.0, positive=True),
    )


@register("depth", "realsense")
def build_realsense(spec: DeviceSpec, context: RigContext) -> RealSenseCamera:
    config = parse_realsense_config(spec, context.config.path)
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise RigConfigError(MISSING_EXTRA) from None
    return RealSenseCamera(config, rs)
