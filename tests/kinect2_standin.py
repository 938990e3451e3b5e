"""A stand-in for pylibfreenect2, because libfreenect2 cannot be installed on these machines (it is built from
source against libusb and a GPU stack; there is no wheel and no Debian package of the binding).

It has the binding's names and call shapes (pylibfreenect2 0.1.4: Freenect2, openDevice(serial bytes, pipeline=),
SyncMultiFrameListener, FrameMap["depth"], Frame(width, height, bytes_per_pixel).asarray(dtype), Registration,
IrCameraParams with fx fy cx cy) and frames shaped like libfreenect2's (depth 512x424 float32 millimetres,
colour 1920x1080 BGRX), so the driver's sequence of calls, its conversions and its deadline run for real. It
says nothing about libfreenect2 itself: its "registration" copies the depth and samples the colour.
"""

from __future__ import annotations

import threading

import numpy as np

DEPTH_W, DEPTH_H, COLOR_W, COLOR_H = 512, 424, 1920, 1080


class FrameType:
    Color, Ir, Depth = 1, 2, 4


class Frame:
    def __init__(self, width: int, height: int, bytes_per_pixel: int, data: np.ndarray | None = None):
        self.width, self.height, self.bytes_per_pixel = width, height, bytes_per_pixel
        self.timestamp = 0
        self.data = np.zeros((height, width, bytes_per_pixel), np.uint8) if data is None else data

    def asarray(self, dtype=None) -> np.ndarray:
        if dtype is np.float32 or (dtype is None and self.data.dtype == np.float32):
            return self.data.view(np.float32).reshape(self.height, self.width)
        return self.data.view(np.uint8).reshape(self.height, self.width, 4)


class IrCameraParams:
    fx, fy, cx, cy = 365.456, 365.456, 254.878, 205.395  # a real unit's, as libfreenect2 reads them from it
    k1, k2, k3, p1, p2 = 0.0905474, -0.26819, 0.0950862, 0.0, 0.0


class ColorCameraParams:
    fx, fy, cx, cy = 1081.37, 1081.37, 959.5, 539.5


class Registration:
    def __init__(self, ir: IrCameraParams, color: ColorCameraParams):
        self.ir, self.color = ir, color

    def undistortDepth(self, depth: Frame, undistorted: Frame) -> None:
        undistorted.data.view(np.float32).reshape(DEPTH_H, DEPTH_W)[:] = depth.asarray(np.float32)

    def apply(self, rgb: Frame, depth: Frame, undistorted: Frame, registered: Frame, enable_filter: bool = True,
              bigdepth=None, color_depth_map=None) -> None:
        self.undistortDepth(depth, undistorted)
        rows = np.linspace(0, COLOR_H - 1, DEPTH_H).astype(int)
        cols = np.linspace(0, COLOR_W - 1, DEPTH_W).astype(int)
        registered.data[:] = rgb.data[rows][:, cols]


class Kinect:
    """The scene one stand-in Kinect sees, as libfreenect2 hands it over: mirrored."""

    def __init__(self, serial: str = "003415165047"):
        self.serial = serial
        self.depth_mm = np.full((DEPTH_H, DEPTH_W), 1000.0, np.float32)
        self.depth_mm[:, : DEPTH_W // 2] = 800.0  # nearer on the left of the mirrored image
        self.depth_mm[0, 0], self.depth_mm[0, 1], self.depth_mm[0, 2], self.depth_mm[0, 3] = 0, np.inf, np.nan, -5
        self.color_bgrx = np.zeros((COLOR_H, COLOR_W, 4), np.uint8)
        self.color_bgrx[:, : COLOR_W // 2, 2] = 255  # red (BGRX: R is byte 2) on the mirrored left
        self.hang = threading.Event()  # set: waitForNewFrame blocks, as on a stalled USB link
        self.started = self.stopped = self.closed = False
        self.frames_given = 0


KINECTS: list[Kinect] = []


class SyncMultiFrameListener:
    def __init__(self, frame_types: int = FrameType.Color | FrameType.Ir | FrameType.Depth):
        self.frame_types = frame_types
        self.kinect: Kinect | None = None

    def waitForNewFrame(self) -> dict[str, Frame]:
        kinect = self.kinect
        if kinect.hang.is_set():
            threading.Event().wait(30.0)
        kinect.frames_given += 1
        depth = Frame(DEPTH_W, DEPTH_H, 4, kinect.depth_mm.copy().view(np.uint8).reshape(DEPTH_H, DEPTH_W, 4))
        depth.timestamp = 1000 + 266 * kinect.frames_given  # 0.125 ms units, 30 Hz
        frames = {"depth": depth}
        if self.frame_types & FrameType.Color:
            frames["color"] = Frame(COLOR_W, COLOR_H, 4, kinect.color_bgrx.copy())
        return frames

    def release(self, frames: dict[str, Frame]) -> None:
        frames.clear()


class Freenect2Device:
    def __init__(self, kinect: Kinect):
        self.kinect = kinect

    def setColorFrameListener(self, listener: SyncMultiFrameListener) -> None:
        listener.kinect = self.kinect

    def setIrAndDepthFrameListener(self, listener: SyncMultiFrameListener) -> None:
        listener.kinect = self.kinect

    def startStreams(self, rgb: bool, depth: bool) -> None:
        self.kinect.started = True

    def getIrCameraParams(self) -> IrCameraParams:
        return IrCameraParams()

    def getColorCameraParams(self) -> ColorCameraParams:
        return ColorCameraParams()

    def getFirmwareVersion(self) -> bytes:
        return b"4.0.3911.0"

    def stop(self) -> None:
        self.kinect.stopped = True

    def close(self) -> None:
        self.kinect.closed = True


class Freenect2:
    def enumerateDevices(self) -> int:
        return len(KINECTS)

    def getDeviceSerialNumber(self, idx: int) -> bytes:
        return KINECTS[idx].serial.encode()

    def openDevice(self, name: bytes, pipeline=None) -> Freenect2Device:
        if not isinstance(name, bytes):
            raise TypeError("a serial is bytes")
        return Freenect2Device(next(k for k in KINECTS if k.serial.encode() == name))


class CpuPacketPipeline:
    pass
