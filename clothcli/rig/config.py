"""Rig files (hardware/*.yaml): which driver each device uses, the workspace box and the motion limits.

A malformed file is refused with the field and the reason (RigConfigError), before any device is opened.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from clothcli.errors import RigConfigError

DEVICE_KINDS = ("arm", "gripper", "tactile", "depth")
HARDWARE_DIR = Path(__file__).resolve().parents[2] / "hardware"
DEFAULT_RIG_PATH = HARDWARE_DIR / "sim.yaml"


@dataclass(frozen=True)
class Workspace:
    """The box (world frame, metres) that every TCP target must lie in."""

    x_m: tuple[float, float]
    y_m: tuple[float, float]
    z_m: tuple[float, float]

    def contains(self, x_m: float, y_m: float, z_m: float) -> bool:
        return (
            self.x_m[0] <= x_m <= self.x_m[1]
            and self.y_m[0] <= y_m <= self.y_m[1]
            and self.z_m[0] <= z_m <= self.z_m[1]
        )


@dataclass(frozen=True)
class Limits:
    max_speed_m_s: float  # any linear move
    max_accel_m_s2: float
    max_grip_force_n: float  # the gripper's force limit is clamped to this
    max_gripper_speed_mm_s: float
    max_width_mm: float  # gripper stroke


@dataclass(frozen=True)
class Procedure:
    """The gripping iteration's parameters (the paper: descend at 5 mm/s, close slowly to a force)."""

    safe_height_m: float = 0.15  # move between grips at this TCP height
    approach_speed_m_s: float = 0.10
    descent_speed_m_s: float = 0.005
    accel_m_s2: float = 0.3
    descent_below_top_m: float = 0.012  # how far below the wrinkle's top the fingertips go
    min_tcp_height_m: float = 0.004  # never lower than this above the table
    open_width_mm: float = 60.0
    close_speed_mm_s: float = 4.0
    grip_force_threshold_n: float = 20.0
    max_frames: int = 60  # give up a closure after this many tactile frames
    max_consecutive_faults: int = 3


@dataclass(frozen=True)
class DeviceSpec:
    kind: str
    driver: str
    params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class RigConfig:
    name: str
    workspace: Workspace
    limits: Limits
    procedure: Procedure
    devices: dict[str, DeviceSpec]
    sim: dict[str, Any]
    path: str

    @property
    def is_simulated(self) -> bool:
        """Every device is of a simulated driver family (its registration says so)."""
        from clothcli.rig.registry import is_simulated  # the registry imports this module

        return all(is_simulated(spec) for spec in self.devices.values())


def load_rig(path: str | Path | None = None) -> RigConfig:
    rig_path = Path(path) if path is not None else DEFAULT_RIG_PATH
    try:
        text = rig_path.read_text(encoding="utf-8")
    except OSError as exc:
        raise RigConfigError(f"cannot read rig file {rig_path}: {exc.strerror or exc}") from None
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}" if mark is not None else ""
        raise RigConfigError(f"rig file {rig_path} is not valid YAML{at}") from None
    return parse_rig(doc, str(rig_path))


def _need(doc: dict, key: str, where: str) -> Any:
    if key not in doc:
        raise RigConfigError(f"{where}: missing field '{key}'")
    return doc[key]


def _number(value: Any, where: str, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise RigConfigError(f"{where}: expected a number, got {value!r}")
    if positive and value <= 0:
        raise RigConfigError(f"{where}: must be > 0, got {value!r}")
    return float(value)


def _range(value: Any, where: str) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise RigConfigError(f"{where}: expected [min, max], got {value!r}")
    lo, hi = _number(value[0], where), _number(value[1], where)
    if lo >= hi:
        raise RigConfigError(f"{where}: min {lo} must be below max {hi}")
    return lo, hi


def parse_matrix(value: Any, shape: tuple[int, int], where: str) -> np.ndarray:
    """A nested list of finite numbers of exactly this shape (e.g. K 3x3, T 4x4)."""
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise RigConfigError(f"{where}: expected a {shape[0]}x{shape[1]} matrix of numbers") from None
    if array.shape != shape:
        raise RigConfigError(f"{where}: expected a {shape[0]}x{shape[1]} matrix, got shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise RigConfigError(f"{where}: matrix holds a non-finite number")
    return array


def parse_intrinsics(value: Any, where: str) -> np.ndarray:
    """A pinhole camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] in pixels."""
    K = parse_matrix(value, (3, 3), where)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise RigConfigError(f"{where}: focal lengths fx, fy must be > 0 pixels")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]) or K[1, 0] != 0:
        raise RigConfigError(f"{where}: camera matrix must be upper triangular with last row [0, 0, 1]")
    return K


def parse_rigid_transform(value: Any, where: str) -> np.ndarray:
    """A 4x4 homogeneous rigid transform (rotation orthonormal with det +1, last row [0, 0, 0, 1]), metres."""
    T = parse_matrix(value, (4, 4), where)
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0]):
        raise RigConfigError(f"{where}: last row must be [0, 0, 0, 1]")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
        raise RigConfigError(f"{where}: the upper-left 3x3 block is not a rotation (orthonormal, det +1)")
    return T


def parse_host(value: Any, where: str) -> str:
    """A host name or IP address: a non-empty string without blanks."""
    if not isinstance(value, str) or not value.strip() or any(c.isspace() for c in value):
        raise RigConfigError(f"{where}: expected a host name or IP address, got {value!r}")
    return value


def _check_device_params(kind: str, params: dict[str, Any], where: str) -> None:
    """Fields that mean the same for every driver are checked at load time, so a typo never opens a device
    (a driver's config checks all of its fields again, and its own, when the rig is built)."""
    for key, value in params.items():
        at = f"{where}: devices.{kind}.{key}"
        if key == "host":
            parse_host(value, at)
        if key == "port" and (isinstance(value, bool) or not isinstance(value, int) or not 0 < value < 65536):
            raise RigConfigError(f"{at}: expected a TCP port 1-65535, got {value!r}")
        if key in ("fps", "width", "height", "timeout_s", "frequency_hz"):
            _number(value, at, positive=True)
        if key == "K":
            parse_intrinsics(value, at)
        if key == "T_cam_to_world":
            parse_rigid_transform(value, at)


def parse_rig(doc: Any, path: str = "<rig>") -> RigConfig:
    where = f"rig file {path}"
    if not isinstance(doc, dict):
        raise RigConfigError(f"{where}: expected a mapping at the top level")
    name = _need(doc, "name", where)
    if not isinstance(name, str) or not name:
        raise RigConfigError(f"{where}: 'name' must be a non-empty string")
    ws = _need(doc, "workspace", where)
    if not isinstance(ws, dict):
        raise RigConfigError(f"{where}: 'workspace' must be a mapping")
    workspace = Workspace(*(_range(_need(ws, k, f"{where}: workspace"), f"{where}: workspace.{k}")
                            for k in ("x_m", "y_m", "z_m")))
    lim = _need(doc, "limits", where)
    if not isinstance(lim, dict):
        raise RigConfigError(f"{where}: 'limits' must be a mapping")
    limits = Limits(**{
        k: _number(_need(lim, k, f"{where}: limits"), f"{where}: limits.{k}", positive=True)
        for k in Limits.__dataclass_fields__
    })
    proc_doc = doc.get("procedure", {}) or {}
    if not isinstance(proc_doc, dict):
        raise RigConfigError(f"{where}: 'procedure' must be a mapping")
    proc_kwargs: dict[str, Any] = {}
    for key, value in proc_doc.items():
        if key not in Procedure.__dataclass_fields__:
            allowed = ", ".join(Procedure.__dataclass_fields__)
            raise RigConfigError(f"{where}: procedure.{key} is not a field; fields: {allowed}")
        number = _number(value, f"{where}: procedure.{key}", positive=key != "min_tcp_height_m")
        proc_kwargs[key] = int(number) if key in ("max_frames", "max_consecutive_faults") else number
    procedure = Procedure(**proc_kwargs)
    dev_doc = _need(doc, "devices", where)
    if not isinstance(dev_doc, dict):
        raise RigConfigError(f"{where}: 'devices' must be a mapping")
    devices: dict[str, DeviceSpec] = {}
    for kind in DEVICE_KINDS:
        spec = _need(dev_doc, kind, f"{where}: devices")
        if not isinstance(spec, dict) or not isinstance(spec.get("driver"), str):
            raise RigConfigError(f"{where}: devices.{kind} needs a 'driver' name")
        params = {k: v for k, v in spec.items() if k != "driver"}
        _check_device_params(kind, params, where)
        devices[kind] = DeviceSpec(kind, spec["driver"], params)
    for kind in dev_doc:
        if kind not in DEVICE_KINDS:
            raise RigConfigError(f"{where}: devices.{kind} is not a device kind ({', '.join(DEVICE_KINDS)})")
    sim = doc.get("sim", {}) or {}
    if not isinstance(sim, dict):
        raise RigConfigError(f"{where}: 'sim' must be a mapping")
    if procedure.grip_force_threshold_n > limits.max_grip_force_n:
        raise RigConfigError(
            f"{where}: procedure.grip_force_threshold_n {procedure.grip_force_threshold_n} exceeds "
            f"limits.max_grip_force_n {limits.max_grip_force_n}"
        )
    return RigConfig(name, workspace, limits, procedure, devices, sim, path)
