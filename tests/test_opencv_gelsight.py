"""The OpenCV GelSight driver on real sources: a video file written with cv2.VideoWriter, a folder of PNG
frames, a named pipe that never delivers (the hang case), and malformed rig fields."""

from __future__ import annotations

import os
import threading

import cv2
import numpy as np
import pytest

from clothcli.errors import DeviceError, RigConfigError
from clothcli.rig.config import DeviceSpec
from clothcli.rig.opencv_gelsight import (
    GelSightConfig,
    OpenCVGelSight,
    load_background,
    save_background,
)
from clothcli.rig.registry import parse_device_config as parse_gelsight_config

H, W = 48, 64


def frame_bgr(i: int) -> np.ndarray:
    """Frame i: a flat level 20 + 20 i with a bright square whose position encodes i too."""
    image = np.full((H, W, 3), 20 + 20 * i, np.uint8)
    image[8:24, 4 + 4 * i:20 + 4 * i] = (250, 120, 30)
    return image


def write_video(path, n: int, fourcc: str = "mp4v", fps: float = 30.0) -> None:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), fps, (W, H))
    assert writer.isOpened()
    for i in range(n):
        writer.write(frame_bgr(i))
    writer.release()


def make_sensor(source, **kw) -> OpenCVGelSight:
    kw.setdefault("realtime", False)
    return OpenCVGelSight(GelSightConfig(source=str(source), sensor_id="gel-A", width=W, height=H, **kw))


@pytest.mark.parametrize(("name", "fourcc"), [("gel.mp4", "mp4v"), ("gel.avi", "MJPG")])
def test_video_file_frames_in_order_as_rgb(tmp_path, name, fourcc):
    write_video(tmp_path / name, 5, fourcc)
    with make_sensor(tmp_path / name, loop=False) as sensor:
        frames = [sensor.read() for _ in range(5)]
        info = sensor.info()
        with pytest.raises(DeviceError, match="yielded no frame"):
            sensor.read()  # no loop: the end of the file is the end
    levels = [float(np.median(f.image_rgb[30:, :, 0])) for f in frames]
    assert levels == pytest.approx([20 + 20 * i for i in range(5)], abs=6)  # lossy codecs
    assert frames[0].image_rgb.shape == (H, W, 3) and frames[0].image_rgb.dtype == np.uint8
    r, g, b = frames[2].image_rgb[16, 16]
    assert r < 60 and b > 200  # BGR (250, 120, 30) from OpenCV becomes RGB (30, 120, 250)
    assert info.details["frame_hw"] == [H, W] and info.details["native_fps"] == pytest.approx(30.0)


def test_folder_of_frames_loops_and_is_paced(tmp_path):
    for i in range(3):
        cv2.imwrite(str(tmp_path / f"frame_{i:03d}.png"), frame_bgr(i))
    (tmp_path / "notes.txt").write_text("not a frame")
    with make_sensor(tmp_path, realtime=True, fps=200.0) as sensor:
        frames = [sensor.read() for _ in range(7)]
    assert [int(f.image_rgb[40, 0, 0]) for f in frames] == [20, 40, 60, 20, 40, 60, 20]  # PNG is exact; loops
    times = [f.time_s for f in frames]
    assert times == sorted(times) and times[-1] >= 6 / 200.0  # paced: frame k no earlier than k / fps


def test_background_is_the_mean_of_frames_and_round_trips_through_png(tmp_path):
    for i in (1, 3):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), np.full((H, W, 3), 10 * i, np.uint8))
    with make_sensor(tmp_path) as sensor:
        background = sensor.capture_background(4)
    assert background.shape == (H, W, 3) and int(background[0, 0, 0]) == 20
    out = tmp_path / "cal" / "gel-A_background.png"
    save_background(out, background)
    assert np.array_equal(load_background(out, (H, W)), background)
    with pytest.raises(DeviceError, match="does not match the sensor's 32x16 frames"):
        load_background(out, (16, 32))


def test_wrong_frame_size_is_refused(tmp_path):
    write_video(tmp_path / "gel.avi", 3, "MJPG")
    sensor = OpenCVGelSight(GelSightConfig(source=str(tmp_path / "gel.avi"), width=640, height=480))
    with pytest.raises(DeviceError, match="delivers 64x48 frames, the rig file asks for 640x480"):
        sensor.connect()


@pytest.mark.parametrize("kind", ["empty folder", "garbage file", "missing"])
def test_a_source_that_yields_nothing_is_a_clear_error(tmp_path, kind):
    if kind == "empty folder":
        source, message = tmp_path, "yielded no frame"
    elif kind == "garbage file":
        source, message = tmp_path / "gel.mp4", "OpenCV cannot open it|yielded no frame"
        source.write_bytes(b"this is not a video" * 10)
    else:
        source, message = tmp_path / "nothing.mp4", "no such file"
    with pytest.raises(DeviceError, match=message):
        make_sensor(source).connect()


def test_a_source_that_blocks_times_out(tmp_path):
    """A named pipe with no writer blocks OpenCV's open forever; the driver gives up after timeout_s."""
    fifo = tmp_path / "gel.mjpg"
    os.mkfifo(fifo)
    sensor = make_sensor(fifo, timeout_s=0.3)
    try:
        with pytest.raises(DeviceError, match="no frame within 0.3 s"):
            sensor.connect()
    finally:
        # unblock the stuck open: a writer that closes at once gives OpenCV end-of-file
        unblock = threading.Thread(target=lambda: os.close(os.open(fifo, os.O_WRONLY)), daemon=True)
        unblock.start()
        unblock.join(timeout=5)


def test_border_crop_and_output_size_as_for_a_gelsight_mini(tmp_path):
    """The Mini streams its whole sensor; the driver cuts the border and area-averages to the recorded size."""
    write_video(tmp_path / "mini.avi", 3, "MJPG")
    with make_sensor(tmp_path / "mini.avi", loop=False, crop_fraction=0.25, output_width=16, output_height=12) as s:
        frame = s.read().image_rgb
        info = s.info()
    assert frame.shape == (12, 16, 3)
    assert info.details["frame_hw"] == [12, 16] and info.details["source_hw"] == [H, W]
    cropped = cv2.cvtColor(frame_bgr(0), cv2.COLOR_BGR2RGB)[12:36, 16:48]  # 25 % off each side of 48x64
    expected = cv2.resize(cropped, (16, 12), interpolation=cv2.INTER_AREA)
    assert np.abs(frame.astype(int) - expected).mean() < 8  # MJPG is lossy


def test_the_gelsight_mini_example_rig_documents_its_capture_settings():
    from pathlib import Path

    from clothcli.rig.config import load_rig

    path = Path(__file__).resolve().parents[1] / "hardware" / "gelsight_mini_rig.yaml"
    config = load_rig(path)
    mini = parse_gelsight_config(config.devices["tactile"], str(path))
    assert (mini.width, mini.height, mini.fps, mini.fourcc) == (3280, 2464, 25.0, "MJPG")
    assert (mini.crop_fraction, mini.output_width, mini.output_height) == (0.15, 320, 240)
    lines = path.read_text().splitlines()
    for line in lines[lines.index("devices:") + 1:]:
        stripped = line.strip()
        if stripped and not stripped.startswith(("#", "- [")) and not stripped.endswith(":"):
            assert "#" in line, f"undocumented field: {line!r}"


def test_read_before_connect_is_refused():
    with pytest.raises(DeviceError, match="not connected"):
        make_sensor("/dev/video99").read()


def test_config_fields(tmp_path):
    rig = tmp_path / "rig.yaml"
    cfg = parse_gelsight_config(DeviceSpec("tactile", "opencv", {"source": "frames", "fps": 30, "width": 640,
                                                                 "height": 480, "background": "bg.png"}), str(rig))
    assert cfg.source == str(tmp_path / "frames")  # relative to the rig file
    assert cfg.background == tmp_path / "bg.png" and (cfg.width, cfg.height, cfg.fps) == (640, 480, 30.0)
    assert parse_gelsight_config(DeviceSpec("tactile", "opencv", {"source": 0}), str(rig)).source == 0
    assert parse_gelsight_config(DeviceSpec("tactile", "opencv", {"source": "/dev/video2"}), str(rig)).source == \
        "/dev/video2"


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({}, "devices.tactile.source: expected a camera index"),
        ({"source": -1}, "devices.tactile.source: must be >= 0"),
        ({"source": 0, "warmup_frames": 1.5}, "devices.tactile.warmup_frames: expected an integer"),
        ({"source": 0, "realtime": "yes"}, "devices.tactile.realtime: expected true or false"),
        ({"source": 0, "exposure": 3}, "devices.tactile.exposure: not a field of driver 'opencv'"),
        ({"source": 0, "crop_fraction": 0.5}, "devices.tactile.crop_fraction: must be below 0.5"),
        ({"source": 0, "crop_fraction": -0.1}, "devices.tactile.crop_fraction: must be >= 0"),
        ({"source": 0, "output_width": 320}, "devices.tactile.output_width: give output_width and output_height"),
        ({"source": 0, "fourcc": "MJPEG"}, "devices.tactile.fourcc: expected four characters"),
    ],
)
def test_malformed_fields(params, message):
    with pytest.raises(RigConfigError, match=message):
        parse_gelsight_config(DeviceSpec("tactile", "opencv", params), "rig.yaml")
