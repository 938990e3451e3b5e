"""Reading one device's fields from a rig file: typed, with defaults, refused with the field and the reason.

Drivers call this from their factory, which build_rig runs before any device is opened, so a malformed
field never reaches hardware. Paths are relative to the rig file's folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from clothcli.errors import RigConfigError
from clothcli.rig.config import DeviceSpec, parse_intrinsics, parse_matrix, parse_rigid_transform

_MISSING = object()


class DeviceParams:
    def __init__(self, spec: DeviceSpec, rig_path: str = "<rig>", allowed: tuple[str, ...] | None = None):
        self.spec, self.rig_path = spec, rig_path
        if allowed is not None:
            unknown = sorted(set(spec.params) - set(allowed))
            if unknown:
                raise self.error(unknown[0], f"not a field of driver '{spec.driver}'; fields: {', '.join(allowed)}")

    def error(self, key: str, reason: str) -> RigConfigError:
        return RigConfigError(f"rig file {self.rig_path}: devices.{self.spec.kind}.{key}: {reason}")

    def has(self, key: str) -> bool:
        return key in self.spec.params

    def _get(self, key: str, default: Any) -> Any:
        if key in self.spec.params:
            return self.spec.params[key]
        if default is _MISSING:
            raise self.error(key, f"missing (driver '{self.spec.driver}' needs it)")
        return default

    def text(self, key: str, default: Any = _MISSING) -> str:
        value = self._get(key, default)
        if not isinstance(value, str) or not value:
            raise self.error(key, f"expected a non-empty string, got {value!r}")
        return value

    def number(self, key: str, default: Any = _MISSING, minimum: float | None = None, positive: bool = False) -> float:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise self.error(key, f"expected a number, got {value!r}")
        if positive and value <= 0:
            raise self.error(key, f"must be > 0, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value!r}")
        return float(value)

    def integer(self, key: str, default: Any = _MISSING, minimum: int | None = None) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.error(key, f"must be >= {minimum}, got {value!r}")
        return value

    def flag(self, key: str, default: bool) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {value!r}")
        return value

    def vector(self, key: str, length: int, default: Any = _MISSING) -> np.ndarray:
        value = self._get(key, default)
        return parse_matrix([value], (1, length), self._where(key))[0]

    def intrinsics(self, key: str = "K") -> np.ndarray:
        return parse_intrinsics(self._get(key, _MISSING), self._where(key))

    def rigid_transform(self, key: str = "T_cam_to_world") -> np.ndarray:
        return parse_rigid_transform(self._get(key, _MISSING), self._where(key))

    def path(self, key: str, default: Any = _MISSING) -> Path:
        value = self._get(key, default)
        if not isinstance(value, (str, Path)) or not str(value):
            raise self.error(key, f"expected a path, got {value!r}")
        path = Path(value).expanduser()
        if not path.is_absolute() and self.rig_path != "<rig>":
            path = Path(self.rig_path).resolve().parent / path
        return path

    def _where(self, key: str) -> str:
        return f"rig file {self.rig_path}: devices.{self.spec.kind}.{key}"
