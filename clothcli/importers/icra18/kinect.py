"""One `KinectFixed_*.npz` → depth in metres, intrinsics, camera-to-world (m), grip point(s) and gripper yaw.

The dataset's README names the arrays but not their units, so each is interpreted by what it holds, and
the choice made is returned in `notes` (stored with the recording):

- `kinect_depth`: integer dtype → millimetres (the Kinect 2 driver's native uint16); float with a
  median valid value above 20 → millimetres; else metres. 0 / NaN = no reading.
- `Mat_K2W` (4×4 camera-to-world): a translation longer than 20 → millimetres, converted to metres (the
  camera stands about 1 m from the table, never 20 m).
- `fetch_points`: a last axis of 2 → depth-image pixels (x = column, y = row, as OpenCV and ROS write
  them), lifted to the world frame through the depth at that pixel (median of a 5×5 window: the Kinect has
  pinholes); a last axis of 3 whose x, y are within ±5 → world metres; larger 3-vectors whose x, y lie in
  the depth image → pixels (the third value ignored). Several rows: the first is the grip point, all of
  them are kept as candidates.
- `fetch_ori`: one number → yaw (degrees if beyond ±2π); 4 numbers → a ROS quaternion (x, y, z, w);
  3 → roll, pitch, yaw; 9 or 16 → a rotation matrix. Anything else → yaw NaN.
- Intrinsics: the first of `INTRINSIC_KEYS` present in the file; otherwise the Kinect 2 depth camera's
  typical factory values `KINECT2_DEPTH_K` (for 512×424; scaled to another image size, approximate).
"""

from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass

import numpy as np

from clothcli.perception.world_frame import depth_to_points

KINECT2_DEPTH_SIZE = (424, 512)  # rows, cols of the Kinect 2 depth stream
KINECT2_DEPTH_K = np.array([[365.5, 0.0, 254.9], [0.0, 365.5, 205.4], [0.0, 0.0, 1.0]])
INTRINSIC_KEYS = ("K", "Mat_K", "camera_K", "camera_matrix", "intrinsics", "Mat_Intrinsic")
REQUIRED_KEYS = ("kinect_depth", "Mat_K2W", "fetch_points", "fetch_ori")
MM_THRESHOLD = 20.0  # a depth median or camera distance above this is millimetres
WORLD_XY_LIMIT_M = 5.0
_PIXEL_WINDOW = 2  # half-size of the window whose median depth lifts a grip pixel


class KinectFileError(ValueError):
    """The npz is unreadable or lacks / garbles an array; the message says which."""


@dataclass(frozen=True)
class KinectCapture:
    depth_m: np.ndarray  # float32 (H, W), NaN = no reading
    K: np.ndarray  # (3, 3) pixels
    T_cam_to_world: np.ndarray  # (4, 4) metres
    grip_points_m: np.ndarray  # (N, 3) world frame; row 0 is the grip point
    yaw_rad: float
    notes: dict[str, str]


def load_kinect(path: str) -> KinectCapture:
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {k: npz[k] for k in npz.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise KinectFileError(f"unreadable npz ({exc})") from None
    missing = [k for k in REQUIRED_KEYS if k not in arrays]
    if missing:
        raise KinectFileError(f"npz lacks {', '.join(missing)} (has {', '.join(sorted(arrays)) or 'nothing'})")
    return interpret(arrays)


def interpret(arrays: dict[str, np.ndarray]) -> KinectCapture:
    """Pure: the npz's arrays → a capture in metres, world frame."""
    notes: dict[str, str] = {}
    depth_m, notes["depth_unit"] = depth_in_metres(arrays["kinect_depth"])
    K, notes["intrinsics"] = intrinsics(arrays, depth_m.shape)
    T, notes["k2w_unit"] = camera_to_world_m(arrays["Mat_K2W"])
    points, notes["grip_point_frame"] = grip_points_world(arrays["fetch_points"], depth_m, K, T)
    yaw, notes["fetch_ori"] = yaw_from_orientation(arrays["fetch_ori"], len(points))
    return KinectCapture(depth_m, K, T, points, yaw, notes)


def depth_in_metres(raw: np.ndarray) -> tuple[np.ndarray, str]:
    depth = np.asarray(raw)
    if depth.ndim == 3 and depth.shape[-1] == 1:
        depth = depth[..., 0]
    if depth.ndim != 2 or depth.size == 0:
        raise KinectFileError(f"kinect_depth must be a 2-D image, got shape {depth.shape}")
    if np.issubdtype(depth.dtype, np.integer):
        unit = "mm"
    elif np.issubdtype(depth.dtype, np.floating):
        valid = depth[np.isfinite(depth) & (depth > 0)]
        unit = "mm" if valid.size and float(np.median(valid)) > MM_THRESHOLD else "m"
    else:
        raise KinectFileError(f"kinect_depth has dtype {depth.dtype}, not a number")
    metres = depth.astype(np.float32) / (1000.0 if unit == "mm" else 1.0)
    metres[~np.isfinite(metres) | (metres <= 0)] = np.nan
    return metres, unit


def intrinsics(arrays: dict[str, np.ndarray], shape: tuple[int, int]) -> tuple[np.ndarray, str]:
    for key in INTRINSIC_KEYS:
        if key in arrays:
            k = np.asarray(arrays[key], np.float64)
            if k.shape in ((3, 3), (4, 4), (3, 4)):
                return k[:3, :3].copy(), f"file:{key}"
            raise KinectFileError(f"{key} has shape {k.shape}, not a 3x3 camera matrix")
    if tuple(shape) == KINECT2_DEPTH_SIZE:
        return KINECT2_DEPTH_K.copy(), "kinect2_default"
    sy, sx = shape[0] / KINECT2_DEPTH_SIZE[0], shape[1] / KINECT2_DEPTH_SIZE[1]
    return KINECT2_DEPTH_K * np.array([[sx], [sy], [1.0]]), "kinect2_default_scaled"


def camera_to_world_m(raw: np.ndarray) -> tuple[np.ndarray, str]:
    T = np.asarray(raw, np.float64)
    if T.shape == (3, 4):
        T = np.vstack([T, [0.0, 0.0, 0.0, 1.0]])
    if T.shape != (4, 4) or not np.isfinite(T).all():
        raise KinectFileError(f"Mat_K2W must be a finite 4x4 transform, got shape {T.shape}")
    if np.linalg.norm(T[:3, 3]) > MM_THRESHOLD:
        T = T.copy()
        T[:3, 3] /= 1000.0
        return T, "mm"
    return T, "m"


def _lift_pixel(u: float, v: float, depth_m: np.ndarray, K: np.ndarray, T: np.ndarray) -> np.ndarray:
    """The world point seen at depth pixel (u = column, v = row), through C's back-projection."""
    h, w = depth_m.shape
    col, row = int(round(u)), int(round(v))
    window = depth_m[max(row - _PIXEL_WINDOW, 0):row + _PIXEL_WINDOW + 1,
                     max(col - _PIXEL_WINDOW, 0):col + _PIXEL_WINDOW + 1]
    known = window[np.isfinite(window)]
    if known.size == 0:
        raise KinectFileError(f"no depth reading around the grip pixel ({u:.0f}, {v:.0f})")
    one = np.full((h, w), np.nan, np.float32)
    one[row, col] = float(np.median(known))
    return depth_to_points(one, K, T)[0].astype(np.float64)


def grip_points_world(raw: np.ndarray, depth_m: np.ndarray, K: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, str]:
    pts = np.asarray(raw, np.float64)
    if pts.ndim == 1:
        pts = pts[None, :]
    if pts.ndim != 2 or pts.shape[0] == 0 or pts.shape[1] not in (2, 3) or not np.isfinite(pts).all():
        raise KinectFileError(f"fetch_points must be (N, 2) pixels or (N, 3) points, got shape {np.shape(raw)}")
    h, w = depth_m.shape
    xy = pts[:, :2]
    if pts.shape[1] == 3 and np.abs(xy).max() <= WORLD_XY_LIMIT_M:
        return pts.copy(), "world"
    inside = (xy[:, 0] >= 0) & (xy[:, 0] <= w - 1) & (xy[:, 1] >= 0) & (xy[:, 1] <= h - 1)
    if not inside[0]:
        raise KinectFileError(f"grip point {pts[0].tolist()} is neither world metres nor a pixel of the "
                              f"{w}x{h} depth image")
    lifted = [_lift_pixel(u, v, depth_m, K, T) for (u, v), ok in zip(xy, inside, strict=True) if ok]
    return np.array(lifted), "pixel"


def yaw_from_orientation(raw: np.ndarray, n_points: int) -> tuple[float, str]:
    ori = np.asarray(raw, np.float64)
    if ori.ndim >= 1 and n_points > 1 and ori.shape[0] == n_points:
        ori = ori[0]
    flat = ori.ravel()
    if not np.isfinite(flat).all():
        return float("nan"), "not finite"
    if flat.size == 1:
        angle = float(flat[0])
        if abs(angle) > 2 * math.pi + 1e-6:
            return math.radians(angle), "yaw_deg"
        return angle, "yaw_rad"
    if flat.size == 4:
        x, y, z, w = flat
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)), "quaternion_xyzw"
    if flat.size == 3:
        return float(flat[2]), "rpy_rad"
    if flat.size in (9, 16):
        R = flat.reshape(int(math.isqrt(flat.size)), -1)
        return math.atan2(R[1, 0], R[0, 0]), "rotation_matrix"
    return float("nan"), f"unrecognised shape {ori.shape}"
