"""A GelSight sensor as a camera through OpenCV: a V4L2 device (index or /dev/video* path), a video file,
or a folder of frames (for offline runs and tests).

The Fingertip GelSight of the paper is a USB camera behind the elastomer at 30 Hz. Opening it asks V4L2 for
the rig file's size and rate, discards warm-up frames (auto exposure and white balance settle in the first
few), and checks the size it really delivers. `capture_background` averages frames of the untouched gel;
`clothcli calibrate gelsight` writes that to the file named by `background`.

Never hanging: OpenCV's read() on a camera can block when the device stops streaming, so each grab runs
on a worker thread (OpenCV releases the GIL while it reads) and a grab that takes longer than `timeout_s`
is a DeviceError. A source that yields no frame at all is a DeviceError naming the source.
Files and folders are paced to `fps` (`realtime: true`) so a replay behaves like the sensor, and loop.

A GelSight Mini is a UVC camera too (`hardware/gelsight_mini_rig.yaml` gives its capture settings): it streams
its full sensor (3280x2464 at 25 fps); as GelSight's own SDK does, `crop_fraction` cuts the dark border off
each side and `output_width`/`output_height` area-average what is left to the size that is recorded.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from clothcli.errors import DeviceError
from clothcli.rig.deadline import DeadlineThread
from clothcli.rig.device import DeviceDriver
from clothcli.rig.driver_config import ConfigFieldError, FieldRef, setting
from clothcli.rig.protocols import DeviceInfo, TactileFrame
from clothcli.rig.registry import RigContext, register
from clothcli.store import durable

# OpenCV's own warnings (e.g. for a missing /dev/video*) would duplicate the one clear line this driver gives
cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


SOURCE_EXPECTED = "expected a camera index, /dev/video* path, video file or folder"


def _read_source(value: object, ref: FieldRef) -> str | int:
    """A V4L2 index (int), a /dev path as given, or a file or folder relative to the rig file."""
    if isinstance(value, bool) or not isinstance(value, (int, str)) or value == "":
        raise ref.error(f"{SOURCE_EXPECTED}, got {value!r}")
    if isinstance(value, int):
        if value < 0:
            raise ref.error(f"must be >= 0, got {value!r}")
        return value
    return value if value.startswith("/dev/") else str(ref.resolve(value))


def _read_fourcc(value: object, ref: FieldRef) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str) or len(value) != 4 or not value.isascii():
        raise ref.error(f"expected four characters such as MJPG or YUYV, got {value!r}")
    return value


@dataclass(frozen=True)
class GelSightConfig:
    """A GelSight's camera (Fingertip GelSight, GelSight Mini: UVC) through OpenCV, or a video file or frames."""

    source: str | int = setting(doc="V4L2 index, /dev/video* path, video file, or folder of frames",
                                read=_read_source, type_text="int | path", missing=SOURCE_EXPECTED,
                                example="/dev/video0")
    sensor_id: str = setting("gelsight", doc="the elastomer in use: change it whenever the gel is replaced")
    width: int | None = setting(None, unit="px", doc="frame width asked of a camera, checked for every source",
                                minimum=1, example=640)
    height: int | None = setting(None, unit="px", doc="frame height, as width", minimum=1, example=480)
    fps: float = setting(30.0, unit="Hz", doc="frame rate asked of a camera; the pace of a file or folder",
                         positive=True)
    warmup_frames: int = setting(10, doc="frames discarded after opening (auto exposure settles)", minimum=0)
    timeout_s: float = setting(2.0, unit="s", doc="longest wait for one frame", positive=True)
    realtime: bool = setting(True, doc="pace files and folders to fps")
    loop: bool = setting(True, doc="restart files and folders at their end")
    background: Path | None = setting(None, doc="no-contact frame (PNG) from `clothcli calibrate gelsight`",
                                      example="calibration/gel_background.png")
    fourcc: str | None = setting(None, doc="stream format asked of V4L2 before the size", read=_read_fourcc,
                                 type_text="str | null", example="MJPG")
    crop_fraction: float = setting(0.0, doc="of width and height, cut off each side before anything else",
                                   minimum=0.0, below=0.5)
    output_width: int | None = setting(None, unit="px", doc="recorded width after the crop (area-averaged)",
                                       minimum=1, example=320)
    output_height: int | None = setting(None, unit="px", doc="recorded height, with output_width", minimum=1,
                                        example=240)

    def validate(self) -> None:
        if (self.output_width is None) != (self.output_height is None):
            raise ConfigFieldError("output_width", "give output_width and output_height together")


class _FolderSource:
    """Sorted image files of a folder, read with cv2.imread."""

    live = False

    def __init__(self, folder: Path):
        self.files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
        self.index = 0
        self.backend = "image folder"

    def grab(self) -> np.ndarray | None:
        while self.index < len(self.files):
            image = cv2.imread(str(self.files[self.index]), cv2.IMREAD_COLOR)
            self.index += 1
            if image is not None:
                return image
        return None

    def rewind(self) -> None:
        self.index = 0

    def native_fps(self) -> float:
        return 0.0

    def release(self) -> None:
        self.files = []


class _CaptureSource:
    """cv2.VideoCapture on a camera (V4L2) or a video file."""

    def __init__(self, source: str | int, config: GelSightConfig, describe: str):
        self.live = isinstance(source, int) or str(source).startswith("/dev/")
        api = cv2.CAP_V4L2 if self.live else cv2.CAP_ANY
        self.capture = cv2.VideoCapture(source, api)
        if not self.capture.isOpened():
            self.capture.release()
            raise DeviceError(f"{describe}: OpenCV cannot open it (not a camera or readable video)")
        if self.live:
            if config.fourcc:
                self.capture.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter_fourcc(*config.fourcc))
            if config.width and config.height:
                self.capture.set(cv2.CAP_PROP_FRAME_WIDTH, config.width)
                self.capture.set(cv2.CAP_PROP_FRAME_HEIGHT, config.height)
            self.capture.set(cv2.CAP_PROP_FPS, config.fps)
        self.backend = self.capture.getBackendName()

    def grab(self) -> np.ndarray | None:
        ok, image = self.capture.read()
        return image if ok and image is not None and image.size else None

    def rewind(self) -> None:
        self.capture.set(cv2.CAP_PROP_POS_FRAMES, 0)

    def native_fps(self) -> float:
        return float(self.capture.get(cv2.CAP_PROP_FPS) or 0.0)

    def release(self) -> None:
        self.capture.release()


class OpenCVGelSight(DeviceDriver):
    """TactileSensor over OpenCV. connect() opens and warms up; read() gives RGB frames at the sensor's rate."""

    where_format, link_attribute = "GelSight {sensor_id} ({source!r})", "_source"

    def __init__(self, config: GelSightConfig):
        super().__init__(config)
        self.sensor_id = config.sensor_id
        self.fps = config.fps
        self._source: _FolderSource | _CaptureSource | None = None
        self._worker: DeadlineThread | None = None
        self._frames_read = 0
        self._t0 = 0.0
        self.frame_shape: tuple[int, int] | None = None  # as recorded (after crop and resize)
        self.source_shape: tuple[int, int] | None = None  # as the source delivers it
        self.background_rgb: np.ndarray | None = None

    def _open(self) -> None:
        source = self.config.source
        if isinstance(source, str) and not source.startswith("/dev/") and not Path(source).exists():
            raise DeviceError(f"{self.where}: no such file, folder or device")
        self._worker = DeadlineThread(f"gelsight-{self.sensor_id}")
        if isinstance(source, str) and Path(source).is_dir():
            self._source = _FolderSource(Path(source))
        else:
            where = self.where
            self._source = self._call(lambda: _CaptureSource(source, self.config, where), "opening the source")
        self._t0 = time.monotonic()
        first = self._grab_bgr(allow_rewind=False)
        for _ in range(self.config.warmup_frames if self._source.live else 0):
            first = self._grab_bgr(allow_rewind=False)
        self._check_size(first)
        if not self._source.live:
            self._source.rewind()  # a file's first frame is data, not warm-up
        self._frames_read = 0
        self._t0 = time.monotonic()
        if self.config.background is not None:
            self.background_rgb = load_background(self.config.background, self.frame_shape)

    def _call(self, fn, what: str):
        """Run fn on the worker thread; a call that outlasts timeout_s is a DeviceError, not a hang."""
        finished, value = self._worker.call(fn, self.config.timeout_s)
        if not finished:
            raise DeviceError(f"{self.where}: no frame within {self.config.timeout_s:g} s ({what})")
        return value

    def _grab_bgr(self, allow_rewind: bool = True) -> np.ndarray:
        image = self._call(self._source.grab, "reading a frame")
        if image is None and allow_rewind and self.config.loop and not self._source.live and self._frames_read:
            self._source.rewind()
            image = self._call(self._source.grab, "reading a frame")
        if image is None:
            raise DeviceError(f"{self.where}: the source yielded no frame"
                              + ("" if self._frames_read else " (empty, unreadable, or not a video)"))
        return image

    def _check_size(self, image: np.ndarray) -> None:
        height, width = image.shape[:2]
        want_w, want_h = self.config.width, self.config.height
        if (want_w and want_w != width) or (want_h and want_h != height):
            raise DeviceError(f"{self.where}: delivers {width}x{height} frames, the rig file asks for "
                              f"{want_w}x{want_h}")
        self.source_shape = (height, width)
        self.frame_shape = self._shaped(image).shape[:2]

    def _shaped(self, image: np.ndarray) -> np.ndarray:
        """The frame as recorded: the border cropped, then area-averaged to the output size, if configured."""
        config = self.config
        if config.crop_fraction:
            h, w = image.shape[:2]
            dy, dx = int(h * config.crop_fraction), int(w * config.crop_fraction)
            image = image[dy:h - dy, dx:w - dx]
        if config.output_width and config.output_height:
            image = cv2.resize(image, (config.output_width, config.output_height), interpolation=cv2.INTER_AREA)
        return image

    def read(self) -> TactileFrame:
        if self._source is None:
            raise self.not_connected()
        if not self._source.live and self.config.realtime:
            due = self._t0 + self._frames_read / self.fps
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        image = self._grab_bgr()
        if image.shape[:2] != self.source_shape:
            raise DeviceError(f"{self.where}: frame size changed to {image.shape[1]}x{image.shape[0]}")
        image = self._shaped(image)
        self._frames_read += 1
        rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
        return TactileFrame(image_rgb=rgb, time_s=time.monotonic() - self._t0)

    def capture_background(self, n_frames: int = 10) -> np.ndarray:
        """Mean of n frames of the untouched gel (noise averages out), uint8 RGB."""
        frames = [self.read().image_rgb.astype(np.float32) for _ in range(max(1, n_frames))]
        return np.clip(np.rint(np.mean(frames, axis=0)), 0, 255).astype(np.uint8)

    def _drop(self) -> None:
        source, worker, self._source, self._worker = self._source, self._worker, None, None
        if worker is not None:
            if source is not None:
                worker.call(source.release, self.config.timeout_s)  # behind any stuck read; never waits longer
            worker.close()

    def info(self) -> DeviceInfo:
        details: dict[str, object] = {"source": self.config.source, "fps": self.fps}
        if self._source is not None:
            details["backend"] = self._source.backend
            if self._source.native_fps():
                details["native_fps"] = round(self._source.native_fps(), 2)
        if self.frame_shape is not None:
            details["frame_hw"] = list(self.frame_shape)
            if self.source_shape != self.frame_shape:
                details["source_hw"] = list(self.source_shape)
        details["background"] = str(self.config.background) if self.background_rgb is not None else "none"
        return DeviceInfo(kind="tactile", driver="opencv", model="GelSight (OpenCV)",
                          version=f"OpenCV {cv2.__version__}", details=details)


def load_background(path: Path, frame_hw: tuple[int, int] | None) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if image is None:
        raise DeviceError(f"GelSight background {path}: missing or unreadable; record it with "
                          f"`clothcli calibrate gelsight`")
    if frame_hw is not None and image.shape[:2] != tuple(frame_hw):
        raise DeviceError(f"GelSight background {path}: {image.shape[1]}x{image.shape[0]} does not match the "
                          f"sensor's {frame_hw[1]}x{frame_hw[0]} frames; record it again")
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def save_background(path: Path, background_rgb: np.ndarray) -> None:
    """Write the background PNG durably (store/durable.py), so a failed write loses nothing."""
    ok, png = cv2.imencode(".png", cv2.cvtColor(background_rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise DeviceError(f"cannot encode the GelSight background for {path}")
    durable.write_bytes(path, png.tobytes())


@register("tactile", "opencv", GelSightConfig)
def build_opencv_gelsight(config: GelSightConfig, context: RigContext) -> OpenCVGelSight:
    return OpenCVGelSight(config)
