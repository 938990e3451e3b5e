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

import queue
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from clothcli.errors import DeviceError
from clothcli.rig.config import DeviceSpec
from clothcli.rig.params import DeviceParams
from clothcli.rig.protocols import DeviceInfo, TactileFrame
from clothcli.rig.registry import RigContext, register
from clothcli.store import durable

# OpenCV's own warnings (e.g. for a missing /dev/video*) would duplicate the one clear line this driver gives
cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


@dataclass(frozen=True)
class GelSightConfig:
    source: str | int  # V4L2 index, /dev/video* path, video file, or folder of frames
    sensor_id: str = "gelsight"
    width: int | None = None  # pixels; requested from a camera, checked for every source
    height: int | None = None
    fps: float = 30.0  # frames per second: requested from a camera, the pace of a file or folder
    warmup_frames: int = 10  # discarded after opening
    timeout_s: float = 2.0  # longest wait for one frame
    realtime: bool = True  # pace files and folders to fps
    loop: bool = True  # restart files and folders at their end
    background: Path | None = None  # the no-contact frame (PNG) from `clothcli calibrate gelsight`
    fourcc: str | None = None  # camera stream format asked of V4L2 (e.g. MJPG), before the size
    crop_fraction: float = 0.0  # of the width and of the height, cut off each side before anything else
    output_width: int | None = None  # recorded frame size after the crop (area-averaged); None: as cropped
    output_height: int | None = None


class _Worker:
    """One daemon thread that runs blocking OpenCV calls, so the caller can give up after a timeout.

    A daemon thread (not a ThreadPoolExecutor, whose threads are joined at exit) so that a device stuck
    in the kernel can never keep the process from exiting.
    """

    def __init__(self, name: str):
        self._jobs: queue.Queue = queue.Queue()
        threading.Thread(target=self._run, name=name, daemon=True).start()

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            fn, box, done = job
            try:
                box.append((True, fn()))
            except BaseException as exc:  # noqa: BLE001 - handed back to the caller
                box.append((False, exc))
            done.set()

    def call(self, fn, timeout_s: float) -> tuple[bool, object]:
        """(finished, result); finished is False when fn is still running after timeout_s."""
        box: list = []
        done = threading.Event()
        self._jobs.put((fn, box, done))
        if not done.wait(timeout_s):
            return False, None
        ok, value = box[0]
        if not ok:
            raise value
        return True, value

    def close(self) -> None:
        self._jobs.put(None)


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


class OpenCVGelSight:
    """TactileSensor over OpenCV. connect() opens and warms up; read() gives RGB frames at the sensor's rate."""

    def __init__(self, config: GelSightConfig):
        self.config = config
        self.sensor_id = config.sensor_id
        self.fps = config.fps
        self._source: _FolderSource | _CaptureSource | None = None
        self._worker: _Worker | None = None
        self._frames_read = 0
        self._t0 = 0.0
        self.frame_shape: tuple[int, int] | None = None  # as recorded (after crop and resize)
        self.source_shape: tuple[int, int] | None = None  # as the source delivers it
        self.background_rgb: np.ndarray | None = None

    def _describe(self) -> str:
        return f"GelSight {self.sensor_id} ({self.config.source!r})"

    def connect(self) -> None:
        if self._source is not None:
            return
        source = self.config.source
        if isinstance(source, str) and not source.startswith("/dev/") and not Path(source).exists():
            raise DeviceError(f"{self._describe()}: no such file, folder or device")
        self._worker = _Worker(f"gelsight-{self.sensor_id}")
        try:
            if isinstance(source, str) and Path(source).is_dir():
                self._source = _FolderSource(Path(source))
            else:
                describe = self._describe()
                self._source = self._call(lambda: _CaptureSource(source, self.config, describe), "opening the source")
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
        except BaseException:
            self.disconnect()
            raise

    def _call(self, fn, what: str):
        """Run fn on the worker thread; a call that outlasts timeout_s is a DeviceError, not a hang."""
        finished, value = self._worker.call(fn, self.config.timeout_s)
        if not finished:
            raise DeviceError(f"{self._describe()}: no frame within {self.config.timeout_s:g} s ({what})")
        return value

    def _grab_bgr(self, allow_rewind: bool = True) -> np.ndarray:
        image = self._call(self._source.grab, "reading a frame")
        if image is None and allow_rewind and self.config.loop and not self._source.live and self._frames_read:
            self._source.rewind()
            image = self._call(self._source.grab, "reading a frame")
        if image is None:
            raise DeviceError(f"{self._describe()}: the source yielded no frame"
                              + ("" if self._frames_read else " (empty, unreadable, or not a video)"))
        return image

    def _check_size(self, image: np.ndarray) -> None:
        height, width = image.shape[:2]
        want_w, want_h = self.config.width, self.config.height
        if (want_w and want_w != width) or (want_h and want_h != height):
            raise DeviceError(f"{self._describe()}: delivers {width}x{height} frames, the rig file asks for "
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
            raise DeviceError(f"{self._describe()}: not connected")
        if not self._source.live and self.config.realtime:
            due = self._t0 + self._frames_read / self.fps
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        image = self._grab_bgr()
        if image.shape[:2] != self.source_shape:
            raise DeviceError(f"{self._describe()}: frame size changed to {image.shape[1]}x{image.shape[0]}")
        image = self._shaped(image)
        self._frames_read += 1
        rgb = cv2.cvtColor(image, cv2.COLOR_BGR2RGB) if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2RGB)
        return TactileFrame(image_rgb=rgb, time_s=time.monotonic() - self._t0)

    def capture_background(self, n_frames: int = 10) -> np.ndarray:
        """Mean of n frames of the untouched gel (noise averages out), uint8 RGB."""
        frames = [self.read().image_rgb.astype(np.float32) for _ in range(max(1, n_frames))]
        return np.clip(np.rint(np.mean(frames, axis=0)), 0, 255).astype(np.uint8)

    def disconnect(self) -> None:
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

    def __enter__(self) -> OpenCVGelSight:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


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


def parse_gelsight_config(spec: DeviceSpec, rig_path: str) -> GelSightConfig:
    allowed = ("source", "sensor_id", "width", "height", "fps", "warmup_frames", "timeout_s", "realtime", "loop",
               "background", "fourcc", "crop_fraction", "output_width", "output_height")
    params = DeviceParams(spec, rig_path, allowed)
    raw = spec.params.get("source")
    if isinstance(raw, bool) or not isinstance(raw, (int, str)) or raw == "":
        raise params.error("source", f"expected a camera index, /dev/video* path, video file or folder, got {raw!r}")
    if isinstance(raw, int):
        source: str | int = params.integer("source", minimum=0)
    elif raw.startswith("/dev/"):
        source = raw
    else:
        source = str(params.path("source"))
    return GelSightConfig(
        source=source,
        sensor_id=params.text("sensor_id", "gelsight"),
        width=params.integer("width", minimum=1) if params.has("width") else None,
        height=params.integer("height", minimum=1) if params.has("height") else None,
        fps=params.number("fps", 30.0, positive=True),
        warmup_frames=params.integer("warmup_frames", 10, minimum=0),
        timeout_s=params.number("timeout_s", 2.0, positive=True),
        realtime=params.flag("realtime", True),
        loop=params.flag("loop", True),
        background=params.path("background") if params.has("background") else None,
        fourcc=_fourcc(params),
        crop_fraction=_crop_fraction(params),
        output_width=params.integer("output_width", minimum=1) if params.has("output_width") else None,
        output_height=params.integer("output_height", minimum=1) if params.has("output_height") else None,
    )


def _fourcc(params: DeviceParams) -> str | None:
    if not params.has("fourcc"):
        return None
    code = params.text("fourcc")
    if len(code) != 4 or not code.isascii():
        raise params.error("fourcc", f"expected four characters such as MJPG or YUYV, got {code!r}")
    return code


def _crop_fraction(params: DeviceParams) -> float:
    if params.has("output_width") != params.has("output_height"):
        raise params.error("output_width", "give output_width and output_height together")
    fraction = params.number("crop_fraction", 0.0, minimum=0.0)
    if fraction >= 0.5:
        raise params.error("crop_fraction", f"must be below 0.5 (a fraction cut off each side), got {fraction:g}")
    return fraction


@register("tactile", "opencv")
def build_opencv_gelsight(spec: DeviceSpec, context: RigContext) -> OpenCVGelSight:
    return OpenCVGelSight(parse_gelsight_config(spec, context.config.path))
