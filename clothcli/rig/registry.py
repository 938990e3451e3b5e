"""Drivers by name: `driver: <name>` in a rig file picks a registered driver of that device kind.

A driver family is a module that registers each of its drivers with `@register(kind, name, Config)` on a
build function `(config, context) -> device`, where `Config` is the driver's frozen config dataclass
(rig/driver_config.py). Families are found through the `clothcli.drivers` entry points of the installed packages
(clothcli's own are listed in its pyproject.toml; a lab's package can add its own the same way) and imported
when a rig file first names one of their drivers, so an optional extra that is not installed only fails
where it is used. The registry knows no family by name, the simulator included, and never looks into the
state a family keeps in the RigContext.
"""

from __future__ import annotations

import functools
import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from clothcli.errors import RigConfigError
from clothcli.rig.config import DEVICE_KINDS, DeviceSpec, RigConfig
from clothcli.rig.driver_config import ConfigFieldError, parse_driver_config
from clothcli.rig.protocols import DepthCamera, Device, TactileSensor
from clothcli.rig.safety import SafeArm, SafeGripper

ENTRY_POINT_GROUP = "clothcli.drivers"
Build = Callable[[Any, "RigContext"], Device]


@dataclass(frozen=True)
class Driver:
    """One registered driver: its device kind, its rig-file name, its config class and how it is built."""

    kind: str
    name: str
    config: type
    build: Build
    simulated: bool = False  # a simulated device: a rig of only these is the simulated rig

    @property
    def summary(self) -> str:
        return (self.config.__doc__ or "").strip().splitlines()[0] if self.config.__doc__ else ""


_DRIVERS: dict[tuple[str, str], Driver] = {}


def register(kind: str, name: str, config: type, simulated: bool = False) -> Callable[[Build], Build]:
    if kind not in DEVICE_KINDS:
        raise ValueError(f"unknown device kind {kind!r}")

    def wrap(build: Build) -> Build:
        _DRIVERS[(kind, name)] = Driver(kind, name, config, build, simulated)
        return build

    return wrap


@dataclass
class RigContext:
    """What a driver's build function may use besides its config."""

    config: RigConfig
    seed: int = 0  # the session's seed: every random choice of the simulated devices derives from it
    garment_id: int | None = None
    garment_seed: int = 0  # the simulated garment generator's seed (catalog garments.sim_seed)
    shared: dict[str, Any] = field(default_factory=dict)  # state a family's devices share (the simulator's World)
    _clock: Callable[[], float] = field(default=time.monotonic, repr=False)

    def clock_s(self) -> float:
        """The rig's time base for host-side timestamps: the host's monotonic clock, unless a family runs on a
        clock of its own (the simulator's virtual one), which then stamps the real devices' readings too."""
        return float(self._clock())

    def use_clock(self, clock: Callable[[], float]) -> None:
        self._clock = clock


# --- families ------------------------------------------------------------------------------------------------
@functools.cache
def families() -> dict[str, str]:
    """Driver name → the module that registers it, from the installed packages' entry points."""
    found = {ep.name: ep.value for ep in entry_points(group=ENTRY_POINT_GROUP)}
    if not found:
        raise RigConfigError(f"no driver is registered: the installed clothcli has no '{ENTRY_POINT_GROUP}' entry "
                             "points (installed before they existed?); run pip install -e . again")
    return found


def _load(name: str, kind: str) -> None:
    module = families().get(name)
    if module is None:
        return
    try:
        importlib.import_module(module)
    except ImportError as exc:
        raise RigConfigError(f"devices.{kind}: driver '{name}' needs a package that is not installed ({exc.name})"
                             ) from None


def driver(kind: str, name: str) -> Driver:
    if (kind, name) not in _DRIVERS:
        _load(name, kind)
    if (kind, name) not in _DRIVERS:
        known = sorted(d.name for d in all_drivers() if d.kind == kind) or sorted(families())
        raise RigConfigError(f"devices.{kind}: unknown driver '{name}'; known: {', '.join(known)}")
    return _DRIVERS[(kind, name)]


def all_drivers() -> list[Driver]:
    """Every driver of every installed family, by kind then name (a family whose module cannot be imported
    is left out: `rig drivers` says which)."""
    for name in families():
        try:
            _load(name, "?")
        except RigConfigError:
            continue
    order = {kind: i for i, kind in enumerate(DEVICE_KINDS)}
    return sorted(_DRIVERS.values(), key=lambda d: (order[d.kind], d.name))


def unloadable_families() -> dict[str, str]:
    """Family name → the reason its module cannot be imported here."""
    missing = {}
    for name, module in families().items():
        try:
            importlib.import_module(module)
        except ImportError as exc:
            missing[name] = f"needs {exc.name}"
    return missing


def is_simulated(spec: DeviceSpec) -> bool:
    return driver(spec.kind, spec.driver).simulated


# --- building ------------------------------------------------------------------------------------------------
def _at(spec: DeviceSpec, rig_path: str) -> str:
    return f"rig file {rig_path}: devices.{spec.kind}"


def parse_device_config(spec: DeviceSpec, rig_path: str = "<rig>") -> Any:
    """A device's block of the rig file as its driver's config dataclass (refused with the field and reason)."""
    entry = driver(spec.kind, spec.driver)
    rig_dir = Path(rig_path).resolve().parent if rig_path != "<rig>" else None
    return parse_driver_config(entry.config, spec.params, driver=spec.driver, at=_at(spec, rig_path), rig_dir=rig_dir)


def build_device(spec: DeviceSpec, context: RigContext) -> Device:
    """The device a rig file describes; an arm or a gripper behind the safety gate (the raw driver is private)."""
    entry = driver(spec.kind, spec.driver)
    config = parse_device_config(spec, context.config.path)
    try:
        device = entry.build(config, context)
    except ConfigFieldError as exc:
        raise RigConfigError(f"{_at(spec, context.config.path)}.{exc.key}: {exc.reason}") from None
    limits = context.config.limits
    if spec.kind == "arm":
        return SafeArm(device, context.config.workspace, limits)
    if spec.kind == "gripper":
        return SafeGripper(device, limits)
    return device


def missing_extra(kind: str, name: str, extra: str, why: str = "") -> RigConfigError:
    """The one line for a rig that names a driver whose optional extra is not installed."""
    return RigConfigError(f"devices.{kind}: driver '{name}' needs the optional extra: pip install "
                          f"'clothcli[{extra}]'" + (f" ({why})" if why else ""))


@dataclass
class Rig:
    """The four devices of one rig, arm and gripper behind the safety gate. Not yet connected."""

    config: RigConfig
    arm: SafeArm
    gripper: SafeGripper
    tactile: TactileSensor
    depth: DepthCamera
    context: RigContext

    def devices(self) -> dict[str, Device]:
        return {"arm": self.arm, "gripper": self.gripper, "tactile": self.tactile, "depth": self.depth}

    def connect(self) -> None:
        """Connect every device; a gripper that needs homing (activation) is homed, through the gate."""
        for device in self.devices().values():
            device.connect()

    def disconnect(self) -> None:
        """Disconnect every device, even if one of them fails to."""
        errors = []
        for device in self.devices().values():
            try:
                device.disconnect()
            except Exception as exc:  # noqa: BLE001 - keep releasing the others
                errors.append(exc)
        if errors:
            raise errors[0]

    def begin_iteration(self, iteration_index: int) -> None:
        """Tell devices a new gripping iteration starts (simulated devices re-seed from it; real ones ignore it).

        This is what makes iteration k of a resumed session identical to iteration k of an uninterrupted one.
        """
        for device in (self.arm, self.gripper, self.tactile, self.depth):
            hook = getattr(device, "begin_iteration", None)
            if callable(hook):
                hook(iteration_index)

    def __enter__(self) -> Rig:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()


def build_rig(config: RigConfig, seed: int = 0, garment_id: int | None = None, garment_seed: int = 0) -> Rig:
    """Every device built (its config read and checked) before any is connected."""
    context = RigContext(config=config, seed=seed, garment_id=garment_id, garment_seed=garment_seed)
    built = {kind: build_device(config.devices[kind], context) for kind in DEVICE_KINDS}
    return Rig(config=config, arm=built["arm"], gripper=built["gripper"], tactile=built["tactile"],
               depth=built["depth"], context=context)
