"""The Kinect v2 driver (`driver: kinect2`): the missing-binding refusal, the conversions on arrays shaped like
libfreenect2's frames, and the driver's calls against a stand-in binding (kinect2_standin.py: libfreenect2
cannot be installed here; the stand-in has the binding's names and frame shapes, nothing of libfreenect2)."""

from __future__ import annotations

import time
import types

import kinect2_standin as standin
import numpy as np
import pytest
import yaml

from clothcli.cli.app import run
from clothcli.errors import DeviceError, DeviceNotConnectedError, RigConfigError
from clothcli.rig.config import DEFAULT_RIG_PATH, DeviceSpec, parse_rig
from clothcli.rig.kinect2 import Kinect2Camera, depth_mm_to_m, ir_params_to_K, registered_to_rgb, unmirror
from clothcli.rig.protocols import DepthCamera
from clothcli.rig.registry import RigContext, build_device, parse_device_config

T = [[1.0, 0.0, 0.0, 0.0], [0.0, -0.91706, 0.398749, -0.460901], [0.0, -0.398749, -0.91706, 1.06],
     [0.0, 0.0, 0.0, 1.0]]


def kinect_rig(**depth) -> dict:
    doc = yaml.safe_load(DEFAULT_RIG_PATH.read_text())
    doc["devices"]["depth"] = {"driver": "kinect2", "T_cam_to_world": T, **depth}
    return doc


def test_without_the_binding_the_rig_names_the_extra(tmp_path, capsys):
    try:
        import pylibfreenect2  # noqa: F401
        pytest.skip("pylibfreenect2 is installed here")
    except (ImportError, OSError):
        pass
    config = parse_rig(kinect_rig(), "k.yaml")
    with pytest.raises(RigConfigError, match=r"driver 'kinect2' needs the optional extra: pip install "
                                             r"'clothcli\[kinect2\]' \(pylibfreenect2, on libfreenect2"):
        build_device(config.devices["depth"], RigContext(config))
    rig = tmp_path / "k.yaml"
    rig.write_text(yaml.safe_dump(kinect_rig()))
    assert run(["--data", str(tmp_path), "rig", "check", "--rig", str(rig)]) == 1
    out = " ".join(capsys.readouterr().out.split())
    assert "clothcli[kinect2]" in out and "Traceback" not in out


def test_its_fields_are_checked_before_the_binding_is_needed():
    with pytest.raises(RigConfigError, match="devices.depth.T_cam_to_world: missing"):
        parse_device_config(DeviceSpec("depth", "kinect2", {}), "k.yaml")
    with pytest.raises(RigConfigError, match="devices.depth.pipeline: expected cpu, opengl, opencl or cuda"):
        parse_device_config(DeviceSpec("depth", "kinect2", {"T_cam_to_world": T, "pipeline": "vulkan"}), "k.yaml")
    cfg = parse_device_config(DeviceSpec("depth", "kinect2", {"T_cam_to_world": T, "serial": 3415165047}), "k.yaml")
    assert cfg.serial == "3415165047" and cfg.rgb is False and cfg.timeout_s == 2.0


# --- conversions, on arrays shaped like libfreenect2's frames ----------------------------------------------
def test_depth_millimetres_become_metres_with_nan_where_there_is_no_reading():
    depth_mm = np.full((424, 512), 1250.0, np.float32)  # libfreenect2's Frame::Depth: float32 mm
    depth_mm[0, :4] = [0.0, np.inf, np.nan, -3.0]  # "non-positive, NaN, and infinity are invalid"
    depth_mm[1, 0] = 4499.0
    depth_m = depth_mm_to_m(depth_mm)
    assert depth_m.shape == (424, 512) and depth_m.dtype == np.float32
    assert np.isnan(depth_m[0, :4]).all() and np.isfinite(depth_m[1:]).all()
    assert depth_m[5, 5] == pytest.approx(1.25) and depth_m[1, 0] == pytest.approx(4.499)


def test_ir_camera_params_become_K_of_the_unmirrored_image():
    ir = types.SimpleNamespace(fx=365.456, fy=365.456, cx=254.878, cy=205.395, k1=0.09, k2=-0.27, k3=0.095,
                               p1=0.0, p2=0.0)
    K = ir_params_to_K(ir)
    assert K.tolist() == [[365.456, 0.0, 511 - 254.878], [0.0, 365.456, 205.395], [0.0, 0.0, 1.0]]
    assert ir_params_to_K(ir, mirrored=False)[0, 2] == pytest.approx(254.878)


def test_the_flip_and_K_agree_on_where_a_point_lands():
    """A point right of the optical axis lands right of the principal point once un-mirrored."""
    ir = types.SimpleNamespace(fx=365.0, fy=365.0, cx=250.0, cy=200.0)
    mirrored = np.zeros((424, 512), np.float32)
    X, Z = 0.2, 1.0  # metres, camera frame (OpenCV axes), on the optical axis' row
    u_true = int(round(365.0 * X / Z + (511 - 250.0)))
    mirrored[200, 511 - u_true] = 1000.0  # libfreenect2 hands the image over mirrored
    K = ir_params_to_K(ir)
    rows, cols = np.nonzero(np.isfinite(depth_mm_to_m(unmirror(mirrored))) & (unmirror(mirrored) > 0))
    x = (cols[0] - K[0, 2]) / K[0, 0] * Z
    assert x == pytest.approx(X, abs=1.0 / 365.0) and rows[0] == 200


def test_registered_bgrx_becomes_rgb():
    bgrx = np.zeros((424, 512, 4), np.uint8)
    bgrx[..., 0], bgrx[..., 1], bgrx[..., 2], bgrx[..., 3] = 10, 20, 30, 255
    rgb = registered_to_rgb(bgrx)
    assert rgb.shape == (424, 512, 3) and rgb[0, 0].tolist() == [30, 20, 10] and rgb.flags.c_contiguous


# --- the driver against the stand-in binding -------------------------------------------------------------
@pytest.fixture
def kinect():
    device = standin.Kinect()
    standin.KINECTS[:] = [device]
    yield device
    device.hang.clear()
    standin.KINECTS.clear()


def camera(**fields) -> Kinect2Camera:
    config = parse_device_config(DeviceSpec("depth", "kinect2", {"T_cam_to_world": T, "warmup_frames": 2, **fields}),
                                 "k.yaml")
    return Kinect2Camera(config, standin)


def test_reads_metres_unmirrored_with_the_devices_intrinsics(kinect):
    cam = camera(rgb=True)
    assert isinstance(cam, DepthCamera) and not cam.is_connected
    with pytest.raises(DeviceNotConnectedError, match="not connected"):
        cam.read()
    with cam:
        assert cam.is_connected and kinect.started and kinect.frames_given == 2  # the warm-up frames
        a, b = cam.read(), cam.read()
    assert not cam.is_connected and kinect.stopped and kinect.closed
    assert a.depth_m.shape == (424, 512) and a.depth_m.dtype == np.float32
    assert a.depth_m[200, 500] == pytest.approx(0.8) and a.depth_m[200, 10] == pytest.approx(1.0)  # un-mirrored
    assert np.isnan(a.depth_m[0, -4:]).all() and np.isfinite(a.depth_m[1:]).all()
    assert a.K[0, 2] == pytest.approx(511 - standin.IrCameraParams.cx) and a.K[0, 0] == standin.IrCameraParams.fx
    assert np.allclose(a.T_cam_to_world, T)
    assert a.rgb.shape == (424, 512, 3) and a.rgb[200, 500].tolist() == [255, 0, 0] and a.rgb[200, 10].max() == 0
    assert b.time_s - a.time_s == pytest.approx(266 * 0.125e-3)  # the device's own clock, 30 Hz
    assert cam.info().version == "firmware 4.0.3911.0"


def test_depth_only_skips_the_colour_stream(kinect):
    with camera() as cam:
        assert cam.read().rgb is None


def test_a_stalled_stream_is_a_clear_error_within_the_deadline(kinect):
    cam = camera(timeout_s=0.3)
    cam.connect()
    kinect.hang.set()
    started = time.monotonic()
    with pytest.raises(DeviceError, match=r"waiting for a frame took longer than 0.3 s"):
        cam.read()
    cam.disconnect()  # behind the stuck wait: gives up after its own deadline, never hangs
    assert time.monotonic() - started < 3.0 and not cam.is_connected


def test_no_kinect_and_a_wrong_serial_are_one_line_each(kinect):
    with pytest.raises(DeviceError, match="Kinect v2 000000000000: not found; found 003415165047"):
        camera(serial="000000000000").connect()
    standin.KINECTS.clear()
    with pytest.raises(DeviceError, match="Kinect v2: none found"):
        camera().connect()


def test_a_pipeline_libfreenect2_was_built_without_is_refused(kinect):
    with pytest.raises(DeviceError, match="built without the cuda pipeline; use pipeline: cpu"):
        camera(pipeline="cuda").connect()
