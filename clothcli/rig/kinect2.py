"""The paper's depth camera, a Microsoft Kinect v2, through libfreenect2's Python binding `pylibfreenect2`
(`driver: kinect2`, optional extra: pip install 'clothcli[kinect2]', after building and installing libfreenect2).

What libfreenect2 delivers, and what the driver makes of it:
- depth: a 512x424 float32 frame in millimetres, in which non-positive, NaN and infinite pixels have no reading.
  The raw frame carries the IR lens' distortion, so `Registration.undistortDepth` maps it onto the pinhole
  image of the IR camera's own intrinsics (`IrCameraParams` fx, fy, cx, cy, read from the device at connect):
  `K` is then exact for the depth image. Metres, NaN where there is no reading, as every depth driver gives.
- colour (`rgb: true`): a 1920x1080 BGRX frame, which `Registration.apply` maps onto that same undistorted
  512x424 depth image (registered colour; a pixel without colour is black), given as RGB.
- both come mirrored. The driver flips them left-right (as iai_kinect2 and rtabmap do), so the camera frame is
  OpenCV's (x right, y down, z forward) and `T_cam_to_world` means what it means for the other cameras; the
  principal point moves with the flip, cx -> (512 - 1) - cx.

Never hanging: each libfreenect2 call that can block (opening the device, starting the streams, waiting for a
frame) runs on a reader thread (rig/deadline.py) and a call that takes longer than `timeout_s` is a
DeviceError, as in the OpenCV driver.

Tested here (libfreenect2 cannot be installed on these machines): the missing-binding refusal, the conversions
(millimetres to metres, invalid pixels, IrCameraParams to K, the flip, BGRX to RGB) on arrays shaped like
libfreenect2's frames, and the driver's calls against a stand-in binding (tests/kinect2_standin.py). NOT tested
without a Kinect: libfreenect2 itself, a real unit's intrinsics and registration, the packet pipelines, USB 3.
"""

from __future__ import annotations

import enum
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from clothcli.errors import DeviceError
from clothcli.rig.deadline import DeadlineThread
from clothcli.rig.device import DeviceDriver
from clothcli.rig.driver_config import RIGID, read_serial_number, setting
from clothcli.rig.protocols import DepthFrame, DeviceInfo
from clothcli.rig.registry import RigContext, missing_extra, register

DEPTH_WIDTH, DEPTH_HEIGHT = 512, 424  # the Kinect v2's time-of-flight sensor
TIMESTAMP_S = 0.125e-3  # a libfreenect2 frame's timestamp counts 0.125 ms
T_EXAMPLE = [[1.0, 0.0, 0.0, 0.0], [0.0, -0.91706, 0.398749, -0.460901], [0.0, -0.398749, -0.91706, 1.06],
             [0.0, 0.0, 0.0, 1.0]]


class Pipeline(enum.Enum):
    """libfreenect2's depth decoders; which exist depends on how libfreenect2 was built."""

    CPU = "CpuPacketPipeline"
    OPENGL = "OpenGLPacketPipeline"
    OPENCL = "OpenCLPacketPipeline"
    CUDA = "CudaPacketPipeline"


@dataclass(frozen=True)
class Kinect2Config:
    """Microsoft Kinect v2 through libfreenect2 (pylibfreenect2); needs the extra clothcli[kinect2]."""

    T_cam_to_world: np.ndarray = setting(doc="camera (OpenCV axes, un-mirrored) to world, your extrinsic "
                                         "calibration", unit="m", matrix=RIGID, example=T_EXAMPLE)
    serial: str | None = setting(None, doc="which Kinect, when several are plugged in (`rig find` lists them)",
                                 read=read_serial_number, type_text="str | null", example="000000000000")
    rgb: bool = setting(False, doc="also the colour camera, registered to the 512x424 depth image")
    pipeline: Pipeline = setting(Pipeline.CPU, doc="libfreenect2's depth decoder (the others are faster, where "
                                 "built)")
    warmup_frames: int = setting(5, doc="frames discarded after the streams start", minimum=0)
    timeout_s: float = setting(2.0, unit="s", doc="longest wait for one frame (and for opening the device)",
                               positive=True)


# --- conversions (pure) ------------------------------------------------------------------------------------
def unmirror(image: np.ndarray) -> np.ndarray:
    """libfreenect2's images are mirrored: flip them left-right (a contiguous copy)."""
    return np.ascontiguousarray(image[:, ::-1])


def depth_mm_to_m(depth_mm: np.ndarray) -> np.ndarray:
    """A libfreenect2 depth frame (float32 mm; non-positive, NaN, inf: no reading) as float32 metres, NaN where
    there is no reading."""
    depth = np.asarray(depth_mm, dtype=np.float32)
    depth_m = depth * np.float32(0.001)
    depth_m[~np.isfinite(depth) | (depth <= 0)] = np.nan
    return depth_m


def ir_params_to_K(params: Any, width: int = DEPTH_WIDTH, mirrored: bool = True) -> np.ndarray:
    """IrCameraParams (fx, fy, cx, cy, pixels) as the 3x3 camera matrix of the undistorted depth image; with
    `mirrored`, of that image flipped left-right (the principal point moves to (width - 1) - cx)."""
    cx = (width - 1) - float(params.cx) if mirrored else float(params.cx)
    return np.array([[float(params.fx), 0.0, cx], [0.0, float(params.fy), float(params.cy)], [0.0, 0.0, 1.0]])


def registered_to_rgb(bgrx: np.ndarray) -> np.ndarray:
    """libfreenect2's registered colour (H, W, 4) BGRX uint8 as (H, W, 3) RGB."""
    return np.ascontiguousarray(np.asarray(bgrx, dtype=np.uint8)[..., 2::-1])


# --- the driver --------------------------------------------------------------------------------------------
class Kinect2Camera(DeviceDriver):
    """DepthCamera over libfreenect2. connect() opens the device, starts its streams and warms up."""

    live = True
    link_attribute = "_device"

    def __init__(self, config: Kinect2Config, lib: Any):
        super().__init__(config)
        self.lib = lib  # the pylibfreenect2 module (or a stand-in with its names)
        self.K: np.ndarray | None = None
        self.serial: str | None = None
        self.firmware = ""
        self._reader: DeadlineThread | None = None
        self._device: Any = None
        self._listener: Any = None
        self._registration: Any = None
        self._frames: tuple[Any, Any] | None = None  # the undistorted depth and registered colour buffers
        self._first_stamp: int | None = None

    @property
    def where(self) -> str:
        return f"Kinect v2 {self.serial or self.config.serial or ''}".rstrip()

    def _call(self, fn: Callable[[], Any], what: str) -> Any:
        finished, value = self._reader.call(fn, self.config.timeout_s)
        if not finished:
            raise DeviceError(f"{self.where}: {what} took longer than {self.config.timeout_s:g} s")
        return value

    def _open(self) -> None:
        lib, cfg = self.lib, self.config
        self._reader = DeadlineThread("kinect2")
        freenect = self._call(lib.Freenect2, "starting libfreenect2")
        count = self._call(freenect.enumerateDevices, "looking for devices")
        serials = [_text(freenect.getDeviceSerialNumber(i)) for i in range(count)]
        if not serials:
            raise DeviceError("Kinect v2: none found (a USB 3 port and its power supply? libfreenect2's Protonect "
                              "checks it)")
        if cfg.serial is not None and cfg.serial not in serials:
            raise DeviceError(f"Kinect v2 {cfg.serial}: not found; found {', '.join(serials)}")
        self.serial = cfg.serial or serials[0]
        pipeline_class = getattr(lib, cfg.pipeline.value, None)
        if pipeline_class is None:
            raise DeviceError(f"{self.where}: this libfreenect2 was built without the {cfg.pipeline.name.lower()} "
                              "pipeline; use pipeline: cpu")
        device = self._call(lambda: freenect.openDevice(self.serial.encode(), pipeline=pipeline_class()),
                            "opening the device")
        self._device = device
        types = lib.FrameType.Depth | (lib.FrameType.Color if cfg.rgb else 0)
        self._listener = lib.SyncMultiFrameListener(types)
        if cfg.rgb:
            device.setColorFrameListener(self._listener)
        device.setIrAndDepthFrameListener(self._listener)
        self._call(lambda: device.startStreams(rgb=cfg.rgb, depth=True), "starting the streams")
        ir = device.getIrCameraParams()
        self._registration = lib.Registration(ir, device.getColorCameraParams())
        self.K = ir_params_to_K(ir)
        self.firmware = _text(device.getFirmwareVersion())
        self._frames = (lib.Frame(DEPTH_WIDTH, DEPTH_HEIGHT, 4), lib.Frame(DEPTH_WIDTH, DEPTH_HEIGHT, 4))
        for _ in range(cfg.warmup_frames):
            self._grab()
        self._first_stamp = None

    def _grab(self) -> tuple[np.ndarray, np.ndarray | None, int]:
        """One frame set from the reader thread: undistorted depth (mm), registered BGRX or None, timestamp."""
        return self._call(self._wait_and_convert, "waiting for a frame")

    def _wait_and_convert(self) -> tuple[np.ndarray, np.ndarray | None, int]:
        undistorted, registered = self._frames
        frames = self._listener.waitForNewFrame()
        try:
            depth = frames["depth"]
            if self.config.rgb:
                self._registration.apply(frames["color"], depth, undistorted, registered)
                bgrx = registered.asarray(np.uint8).copy()
            else:
                self._registration.undistortDepth(depth, undistorted)
                bgrx = None
            return undistorted.asarray(np.float32).copy(), bgrx, int(depth.timestamp)
        finally:
            self._listener.release(frames)

    def read(self) -> DepthFrame:
        if not self.is_connected:
            raise self.not_connected()
        depth_mm, bgrx, stamp = self._grab()
        if depth_mm.shape != (DEPTH_HEIGHT, DEPTH_WIDTH):
            raise DeviceError(f"{self.where}: a depth frame of {depth_mm.shape[1]}x{depth_mm.shape[0]}, not 512x424")
        if self._first_stamp is None:
            self._first_stamp = stamp
        return DepthFrame(depth_m=depth_mm_to_m(unmirror(depth_mm)), K=self.K.copy(),
                          T_cam_to_world=self.config.T_cam_to_world.copy(),
                          rgb=registered_to_rgb(unmirror(bgrx)) if bgrx is not None else None,
                          time_s=((stamp - self._first_stamp) % 2**32) * TIMESTAMP_S)

    def _drop(self) -> None:
        device, reader, self._device, self._reader = self._device, self._reader, None, None
        if device is not None and reader is not None:
            def stop() -> None:
                device.stop()
                device.close()

            reader.call(stop, self.config.timeout_s)  # behind a stuck wait it gives up; never waits longer
        if reader is not None:
            reader.close()
        self._listener = self._registration = self._frames = None

    def info(self) -> DeviceInfo:
        details: dict[str, object] = {"serial": self.serial or self.config.serial or "", "size": "512x424",
                                      "pipeline": self.config.pipeline.name.lower(), "rgb": self.config.rgb}
        if self.K is not None:
            details["K_fx_fy_cx_cy"] = [round(v, 2) for v in (self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2])]
        return DeviceInfo(kind="depth", driver="kinect2", model="Microsoft Kinect v2 (libfreenect2)",
                          version=f"firmware {self.firmware}" if self.firmware else "", details=details)


def _text(value: bytes | str) -> str:
    return value.decode(errors="replace") if isinstance(value, bytes) else str(value)


def load_binding() -> Any:
    """pylibfreenect2, or the rig is refused with one line naming the extra (and libfreenect2 beneath it)."""
    try:
        import pylibfreenect2
    except (ImportError, OSError):  # OSError: the binding is there, libfreenect2's shared library is not
        raise missing_extra("depth", "kinect2", "kinect2", "pylibfreenect2, on libfreenect2 built and installed "
                            "first") from None
    return pylibfreenect2


@register("depth", "kinect2", Kinect2Config)
def build_kinect2(config: Kinect2Config, context: RigContext) -> Kinect2Camera:
    return Kinect2Camera(config, load_binding())
