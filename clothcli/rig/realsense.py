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

from clothcli.errors import DeviceError
from clothcli.rig.device import DeviceDriver
from clothcli.rig.driver_config import RIGID, read_serial_number, setting
from clothcli.rig.protocols import DepthFrame, DeviceInfo
from clothcli.rig.registry import RigContext, missing_extra, register
from clothcli.rig.replay import depth_counts_to_m

T_EXAMPLE = [[1.0, 0.0, 0.0, 0.0], [0.0, -0.91706, 0.398749, -0.34785], [0.0, -0.398749, -0.91706, 0.8],
             [0.0, 0.0, 0.0, 1.0]]


@dataclass(frozen=True)
class RealSenseConfig:
    """Intel RealSense depth camera (D400 series) through pyrealsense2; needs the extra clothcli[realsense]."""

    T_cam_to_world: np.ndarray = setting(doc="camera (OpenCV axes) to world, from your extrinsic calibration",
                                         unit="m", matrix=RIGID, example=T_EXAMPLE)
    serial: str | None = setting(None, doc="which camera, when several are plugged in (`rig find` lists them)",
                                 read=read_serial_number, type_text="str | null", example="000000000000")
    width: int = setting(640, unit="px", doc="depth stream width", minimum=1)
    height: int = setting(480, unit="px", doc="depth stream height", minimum=1)
    fps: int = setting(30, unit="Hz", doc="frame rate", minimum=1)
    rgb: bool = setting(False, doc="also stream colour, aligned to the depth image")
    warmup_frames: int = setting(15, doc="frames discarded after start (auto exposure settles)", minimum=0)
    timeout_s: float = setting(2.0, unit="s", doc="longest wait for one frame", positive=True)


def intrinsics_to_K(intrinsics: Any) -> np.ndarray:
    """rs.intrinsics (fx, fy, ppx, ppy, pixels) → 3x3 camera matrix."""
    return np.array([[intrinsics.fx, 0.0, intrinsics.ppx], [0.0, intrinsics.fy, intrinsics.ppy], [0.0, 0.0, 1.0]])


class RealSenseCamera(DeviceDriver):
    link_attribute = "_pipeline"

    def __init__(self, config: RealSenseConfig, rs_module: Any):
        super().__init__(config)
        self.rs = rs_module
        self._pipeline: Any = None
        self._align: Any = None
        self.K: np.ndarray | None = None
        self.depth_scale_m = 0.0
        self._device_info: dict[str, str] = {}
        self._t0 = 0.0

    @property
    def where(self) -> str:
        return f"RealSense {self.config.serial}" if self.config.serial else "RealSense"

    def _open(self) -> None:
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

    def _frames(self) -> Any:
        try:
            frames = self._pipeline.wait_for_frames(int(self.config.timeout_s * 1000))
        except RuntimeError as exc:
            raise DeviceError(f"RealSense: no frame within {self.config.timeout_s:g} s ({exc})") from None
        return self._align.process(frames) if self._align is not None else frames

    def read(self) -> DepthFrame:
        if self._pipeline is None:
            raise self.not_connected()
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

    def _drop(self) -> None:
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


@register("depth", "realsense", RealSenseConfig)
def build_realsense(config: RealSenseConfig, context: RigContext) -> RealSenseCamera:
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise missing_extra("depth", "realsense", "realsense") from None
    return RealSenseCamera(config, rs)
