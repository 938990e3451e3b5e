"""Interpreting one KinectFixed npz: units, frames and orientation forms, decided by what the arrays hold."""

from __future__ import annotations

import math

import numpy as np
import pytest
from icra18_fixture import K_DEPTH, RIDGE_HEIGHT_M, T_CAM_TO_WORLD, project, render_depth_m

from clothcli.importers.icra18.kinect import (
    KINECT2_DEPTH_K,
    KinectFileError,
    camera_to_world_m,
    depth_in_metres,
    interpret,
    intrinsics,
    load_kinect,
    yaw_from_orientation,
)
from clothcli.importers.icra18.trial import depth_patch

RIDGE_X = 0.03
GRIP = np.array([RIDGE_X, -0.02, RIDGE_HEIGHT_M])


@pytest.fixture(scope="module")
def depth_m() -> np.ndarray:
    return render_depth_m(RIDGE_X)


def arrays(depth, points, ori=np.array([0.3]), T=T_CAM_TO_WORLD, **extra):
    return {"kinect_depth": depth, "Mat_K2W": T, "fetch_points": points, "fetch_ori": ori, **extra}


def test_depth_units_are_detected_from_dtype_and_range(depth_m):
    mm = np.round(depth_m * 1000).astype(np.uint16)
    mm[0, 0] = 0
    got, unit = depth_in_metres(mm)
    assert unit == "mm" and np.isnan(got[0, 0]) and abs(float(np.nanmedian(got)) - np.median(depth_m)) < 1e-3
    assert depth_in_metres(depth_m.astype(np.float32))[1] == "m"
    assert depth_in_metres((depth_m * 1000).astype(np.float32))[1] == "mm"
    assert depth_in_metres(depth_m[..., None])[0].shape == depth_m.shape
    with pytest.raises(KinectFileError, match="2-D image"):
        depth_in_metres(np.zeros((4, 4, 3)))


def test_camera_to_world_translation_in_millimetres_becomes_metres():
    T_mm = T_CAM_TO_WORLD.copy()
    T_mm[:3, 3] *= 1000
    T, unit = camera_to_world_m(T_mm)
    assert unit == "mm" and np.allclose(T, T_CAM_TO_WORLD)
    assert camera_to_world_m(T_CAM_TO_WORLD)[1] == "m"
    with pytest.raises(KinectFileError, match="4x4"):
        camera_to_world_m(np.eye(3))


def test_grip_pixel_is_lifted_to_the_world_point_it_sees(depth_m):
    u, v = project(GRIP)
    cap = interpret(arrays(np.round(depth_m * 1000).astype(np.uint16), np.array([u, v])))
    assert cap.notes["grip_point_frame"] == "pixel"
    assert np.linalg.norm(cap.grip_points_m[0] - GRIP) < 0.004  # a depth pixel is about 3 mm at 1 m


def test_world_grip_points_are_kept_and_several_rows_become_candidates(depth_m):
    pts = np.array([GRIP, GRIP + [0.01, 0.0, 0.0]])
    cap = interpret(arrays(depth_m, pts, ori=np.array([[0.1], [0.2]])))
    assert cap.notes["grip_point_frame"] == "world"
    assert np.allclose(cap.grip_points_m, pts) and cap.yaw_rad == pytest.approx(0.1)


def test_a_grip_point_that_is_neither_world_nor_pixel_is_refused(depth_m):
    with pytest.raises(KinectFileError, match="neither world metres nor a pixel"):
        interpret(arrays(depth_m, np.array([900.0, 30.0])))
    with pytest.raises(KinectFileError, match="fetch_points must be"):
        interpret(arrays(depth_m, np.zeros((1, 5))))


def test_a_grip_pixel_over_a_hole_is_refused(depth_m):
    u, v = project(GRIP)
    holed = depth_m.copy()
    holed[int(v) - 3:int(v) + 4, int(u) - 3:int(u) + 4] = 0
    with pytest.raises(KinectFileError, match="no depth reading"):
        interpret(arrays(holed, np.array([u, v])))


@pytest.mark.parametrize("ori, yaw, form", [
    (np.array([0.4]), 0.4, "yaw_rad"),
    (np.array(30.0), math.radians(30), "yaw_deg"),
    (np.array([0, 0, math.sin(0.35), math.cos(0.35)]), 0.7, "quaternion_xyzw"),
    (np.array([0.1, 0.2, -0.9]), -0.9, "rpy_rad"),
    (np.array([[math.cos(1.1), -math.sin(1.1), 0], [math.sin(1.1), math.cos(1.1), 0], [0, 0, 1]]), 1.1,
     "rotation_matrix"),
])
def test_orientation_forms_give_the_yaw(ori, yaw, form):
    got, how = yaw_from_orientation(ori, 1)
    assert how == form and got == pytest.approx(yaw)


def test_unknown_orientation_is_nan_not_a_guess():
    got, how = yaw_from_orientation(np.zeros(5), 1)
    assert math.isnan(got) and "unrecognised" in how


def test_intrinsics_come_from_the_file_else_the_kinect2_default():
    K_file = K_DEPTH * 1.01
    K_file[2, 2] = 1
    K, source = intrinsics({"K": K_file}, (424, 512))
    assert source == "file:K" and np.allclose(K, K_file)
    K, source = intrinsics({}, (424, 512))
    assert source == "kinect2_default" and np.allclose(K, KINECT2_DEPTH_K)
    K, source = intrinsics({}, (212, 256))
    assert source == "kinect2_default_scaled" and K[0, 0] == pytest.approx(KINECT2_DEPTH_K[0, 0] / 2)


def test_depth_patch_is_centred_on_the_ridge_and_has_its_height(depth_m):
    cap = interpret(arrays(depth_m.astype(np.float32), GRIP[None, :]))
    patch = depth_patch(cap.depth_m, cap.K, cap.T_cam_to_world, cap.grip_points_m[0][:2])
    n = patch.shape[0]
    assert np.isfinite(patch).mean() > 0.95
    centre = float(np.nanmean(patch[n // 2 - 1:n // 2 + 1, n // 2 - 1:n // 2 + 1]))
    assert centre == pytest.approx(RIDGE_HEIGHT_M, abs=0.002)
    # columns run along +x: the ridge (along y) is a column of maxima, the patch edges are lower
    profile = np.nanmean(patch, axis=0)
    assert abs(int(np.nanargmax(profile)) - n // 2) <= 2 and profile[0] < RIDGE_HEIGHT_M / 2


def test_load_kinect_names_missing_arrays_and_unreadable_files(tmp_path, depth_m):
    path = tmp_path / "k.npz"
    np.savez(path, kinect_depth=depth_m, Mat_K2W=T_CAM_TO_WORLD)
    with pytest.raises(KinectFileError, match="lacks fetch_points, fetch_ori"):
        load_kinect(str(path))
    path.write_bytes(b"PK\x03\x04 not really")
    with pytest.raises(KinectFileError, match="unreadable npz"):
        load_kinect(str(path))
