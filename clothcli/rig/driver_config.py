"""A driver's config: one frozen dataclass per driver, each field with its default, unit and meaning, once.

A driver declares what its block of a rig file may hold as a frozen dataclass whose fields are made with
`setting(...)`. The default is written there and nowhere else; the unit and a one-line meaning travel as the
field's metadata; the field's type says how a YAML value is read (bool, int, float, str, Path relative to the
rig file, an Enum by name, an optional `X | None`, a fixed-length tuple, a 3x3 camera matrix or a 4x4 rigid
transform, or a nested config dataclass). `parse_driver_config` reads a device's block into that dataclass and
refuses an unknown field, a missing one, or a value of the wrong type or range with the YAML field and the
reason; `describe_config` lists the fields (type, unit, default, meaning) for `clothcli rig drivers` and
the README's per-driver YAML blocks (`yaml_block`), so those can never drift from the code.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import math
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from clothcli.errors import RigConfigError
from clothcli.rig.config import parse_host, parse_intrinsics, parse_matrix, parse_rigid_transform

REQUIRED = dataclasses.MISSING
INTRINSICS, RIGID = "intrinsics", "rigid"  # the two kinds of matrix a rig file holds


class ConfigFieldError(Exception):
    """Raised by a config class's `validate` or a driver's build function: names the field and the reason.

    The registry turns it into a RigConfigError with the rig file and the device (`devices.<kind>.<key>`)."""

    def __init__(self, key: str, reason: str):
        super().__init__(f"{key}: {reason}")
        self.key, self.reason = key, reason


@dataclass(frozen=True)
class FieldRef:
    """Where a value stands in the rig file, for a custom reader's error and for paths relative to the file."""

    at: str  # "rig file hardware/x.yaml: devices.tactile.source"
    rig_dir: Path | None

    def error(self, reason: str) -> RigConfigError:
        return RigConfigError(f"{self.at}: {reason}")

    def resolve(self, value: str | Path) -> Path:
        path = Path(value).expanduser()
        return self.rig_dir / path if not path.is_absolute() and self.rig_dir is not None else path


Reader = Callable[[Any, FieldRef], Any]


def read_host(value: Any, ref: FieldRef) -> str:
    """The reader of every driver's `host`: the same check the rig file's load runs."""
    return parse_host(value, ref.at)


def read_serial_number(value: Any, ref: FieldRef) -> str | None:
    """A device's serial number as text (YAML reads an all-digit one as a number)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (str, int)) or value == "":
        raise ref.error(f"expected the camera's serial number, got {value!r}")
    return str(value)


def setting(default: Any = REQUIRED, *, doc: str, factory: Callable[[], Any] | None = None, unit: str = "",
            minimum: float | None = None,
            maximum: float | None = None, positive: bool = False, below: float | None = None,
            read: Reader | None = None, matrix: str | None = None, type_text: str | None = None,
            example: Any = None, missing: str | None = None, key: str | None = None, shown: bool = False) -> Any:
    """A config field: its default (none: required), a one-line meaning, its unit, and how it is checked.

    `minimum`/`maximum` (inclusive), `positive` (> 0) and `below` (exclusive) bound a number; `read` replaces
    the type's reader; `matrix` reads a 3x3 camera matrix (INTRINSICS) or a 4x4 rigid transform (RIGID);
    `example` is what the README block shows for a required field or one without a default; `missing` is
    the reason given when a required field is absent (default: "missing (driver X needs it)"); `key` is the
    field's name in the rig file where it differs from the attribute's; `shown` puts an optional field's example
    in the README block as a value rather than as a comment (where the defaults need it, e.g. Robotiq `serial`)."""
    metadata = {"doc": doc, "unit": unit, "minimum": minimum, "maximum": maximum, "positive": positive,
                "below": below, "read": read, "matrix": matrix, "type_text": type_text, "example": example,
                "missing": missing, "key": key, "shown": shown}
    if factory is not None:  # a mutable default (an array): made anew for each config
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


# --- reading a rig file's block ------------------------------------------------------------------------------
def parse_driver_config(cls: type, params: Mapping[str, Any], *, driver: str, at: str, rig_dir: Path | None,
                   nested: bool = False) -> Any:
    """`params` (a device's block, less `driver`) as an instance of `cls`; `at` is "rig file X: devices.kind"."""
    names = [yaml_key(f) for f in dataclasses.fields(cls)]
    for key in params:
        if key not in names:
            if nested:
                raise RigConfigError(f"{at}: '{key}' is not a field ({', '.join(names)})")
            raise RigConfigError(f"{at}.{key}: not a field of driver '{driver}'; fields: {', '.join(names)}")
    hints = typing.get_type_hints(cls)
    values = {}
    for f in dataclasses.fields(cls):
        key = yaml_key(f)
        if key not in params:
            if f.default is REQUIRED and f.default_factory is REQUIRED:
                reason = f.metadata.get("missing") or f"missing (driver '{driver}' needs it)"
                raise RigConfigError(f"{at}.{key}: {reason}")
            continue
        values[f.name] = _read(hints[f.name], f.metadata, params[key], FieldRef(f"{at}.{key}", rig_dir), driver)
    config = cls(**values)
    validate = getattr(config, "validate", None)
    if callable(validate):
        try:
            validate()
        except ConfigFieldError as exc:
            raise RigConfigError(f"{at}.{exc.key}: {exc.reason}") from None
    return config


def yaml_key(f: dataclasses.Field) -> str:
    return f.metadata.get("key") or f.name


def _optional(hint: Any) -> tuple[Any, bool]:
    """(the type inside `X | None`, True) or (hint, False)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if len(args) == 1 and len(typing.get_args(hint)) == 2:
            return args[0], True
    return hint, False


def _read(hint: Any, meta: Mapping[str, Any], value: Any, ref: FieldRef, driver: str) -> Any:
    base, optional = _optional(hint)
    if meta.get("read") is not None:
        return meta["read"](value, ref)
    if optional and value is None:
        return None
    if meta.get("matrix") == INTRINSICS:
        return parse_intrinsics(value, ref.at)
    if meta.get("matrix") == RIGID:
        return parse_rigid_transform(value, ref.at)
    if base is bool:
        if not isinstance(value, bool):
            raise ref.error(f"expected true or false, got {value!r}")
        return value
    if base is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ref.error(f"expected an integer, got {value!r}")
        return _bounded(value, meta, ref)
    if base is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ref.error(f"expected a number, got {value!r}")
        return float(_bounded(value, meta, ref))
    if base is str:
        if not isinstance(value, str) or not value:
            raise ref.error(f"expected a non-empty string, got {value!r}")
        return value
    if base is Path:
        if not isinstance(value, (str, Path)) or not str(value):
            raise ref.error(f"expected a path, got {value!r}")
        return ref.resolve(value)
    if isinstance(base, type) and issubclass(base, enum.Enum):
        names = [m.name.lower() for m in base]
        if not isinstance(value, str) or value.lower() not in names:
            raise ref.error(f"expected {_choices(names)}, got {value!r}")
        return base[value.upper()]
    if typing.get_origin(base) is tuple:
        length = len(typing.get_args(base))
        return tuple(float(v) for v in parse_matrix([value], (1, length), ref.at)[0])
    if dataclasses.is_dataclass(base):
        fields = ", ".join(yaml_key(f) for f in dataclasses.fields(base))
        if not isinstance(value, Mapping):
            raise ref.error(f"expected a mapping of {fields}")
        return parse_driver_config(base, value, driver=driver, at=ref.at, rig_dir=ref.rig_dir, nested=True)
    raise TypeError(f"{ref.at}: no reader for a field of type {hint!r}")  # a config class's bug, not the user's


def _bounded(value: float, meta: Mapping[str, Any], ref: FieldRef) -> float:
    if meta.get("positive") and value <= 0:
        raise ref.error(f"must be > 0, got {value!r}")
    if meta.get("minimum") is not None and value < meta["minimum"]:
        raise ref.error(f"must be >= {meta['minimum']:g}, got {value!r}")
    if meta.get("maximum") is not None and value > meta["maximum"]:
        raise ref.error(f"must be <= {meta['maximum']:g}, got {value!r}")
    if meta.get("below") is not None and value >= meta["below"]:
        raise ref.error(f"must be below {meta['below']:g}, got {value!r}")
    return value


def _choices(names: list[str]) -> str:
    return names[0] if len(names) == 1 else f"{', '.join(names[:-1])} or {names[-1]}"


# --- describing them -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FieldInfo:
    """One field as `clothcli rig drivers` lists it."""

    name: str
    type_text: str
    unit: str
    default: Any  # REQUIRED where the rig file must give it
    doc: str
    example: Any = None
    shown: bool = False

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    @property
    def default_text(self) -> str:
        return "required" if self.required else yaml_value(self.default)


def describe_config(cls: type) -> list[FieldInfo]:
    hints = typing.get_type_hints(cls)
    rows = []
    for f in dataclasses.fields(cls):
        default = f.default if f.default_factory is REQUIRED else f.default_factory()
        rows.append(FieldInfo(yaml_key(f), f.metadata.get("type_text") or type_text(hints[f.name], f.metadata),
                                f.metadata.get("unit", ""), default, f.metadata.get("doc", ""),
                                f.metadata.get("example"), bool(f.metadata.get("shown"))))
    return rows


def type_text(hint: Any, meta: Mapping[str, Any]) -> str:
    base, optional = _optional(hint)
    if meta.get("matrix") == INTRINSICS:
        text = "3x3 matrix"
    elif meta.get("matrix") == RIGID:
        text = "4x4 matrix"
    elif isinstance(base, type) and issubclass(base, enum.Enum):
        text = " | ".join(m.name.lower() for m in base)
    elif typing.get_origin(base) is tuple:
        text = f"[{len(typing.get_args(base))} numbers]"
    elif dataclasses.is_dataclass(base):
        text = "mapping"
    else:
        text = {bool: "bool", int: "int", float: "float", str: "str", Path: "path"}.get(base, str(base))
    return f"{text} | null" if optional else text


def yaml_value(value: Any) -> str:
    """A value as a rig file writes it."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, enum.Enum):
        return value.name.lower()
    if isinstance(value, (int, float)):
        return repr(value)
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(yaml_value(v) for v in value) + "]"
    if isinstance(value, np.ndarray):
        return yaml_value(value.tolist())
    if dataclasses.is_dataclass(value):
        return "{" + ", ".join(f"{yaml_key(f)}: {yaml_value(getattr(value, f.name))}"
                               for f in dataclasses.fields(value)) + "}"
    text = str(value)
    try:  # a string YAML would read as something else (a serial of digits, "yes") is quoted
        plain = yaml.safe_load(text) == text
    except yaml.YAMLError:
        plain = False
    return text if plain else json.dumps(text)


def yaml_block(kind: str, driver: str, cls: type, comment_column: int = 30) -> str:
    """The device's block of a rig file with every field, its default (or example) and its comment; a field
    without a default and without an example stands commented out."""
    lines = [f"{kind}:", f"  driver: {driver}"]
    for row in describe_config(cls):
        shown = row.example if row.required or row.default is None else row.default
        if isinstance(shown, np.ndarray):
            shown = shown.tolist()
        matrix = isinstance(shown, list) and bool(shown) and all(isinstance(r, list) for r in shown)
        value = "" if matrix else f" {yaml_value(shown)}" if shown is not None or row.required else ""
        active = row.required or row.default is not None or row.shown
        text = f"  {row.name}:{value}" if active else f"  # {row.name}:{value}"
        comment = "; ".join(p for p in ("required" if row.required else "",
                                        f"{row.unit}: {row.doc}" if row.unit else row.doc) if p)
        lines.append(f"{text:<{comment_column}}# {comment}" if len(text) < comment_column else f"{text}  # {comment}")
        if matrix:
            lines.extend(f"    {'# ' if text.lstrip().startswith('#') else ''}- {yaml_value(r)}" for r in shown)
    return "\n".join(lines)
