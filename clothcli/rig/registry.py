"""Drivers by name: `driver: sim | wsg50 | ur_rtde | robotiq | opencv | realsense | replay` in a rig file.

A driver module registers a factory with @register(kind, name). Factories receive the DeviceSpec and a
RigContext (the rig config, the seed, and a dict that simulated devices use to share one World). Driver
modules are imported lazily, so an optional extra that is not installed only fails when it is used.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from clothcli.errors import RigConfigError
from clothcli.rig.config import DEVICE_KINDS, DeviceSpec, RigConfig
from clothcli.rig.safety import SafeArm, SafeGripper

Factory = Callable[[DeviceSpec, "RigContext"], Any]
_FACTORIES: dict[tuple[str, str], Factory] = {}

# driver name → module that registers it (imported on first use)
DRIVER_MODULES: dict[str, str] = {
    "sim": "clothcli.sim.devices",
    "wsg50": "clothcli.rig.wsg50",
    "ur_rtde": "clothcli.rig.ur_rtde",
    "robotiq": "clothcli.rig.robotiq",
    "opencv": "clothcli.rig.opencv_gelsight",
    "realsense": "clothcli.rig.realsense",
    "replay": "clothcli.rig.replay",
}


@dataclass
class RigContext:
    config: RigConfig
    seed: int = 0  # the session's seed: every random choice of the simulated devices derives from it
    garment_id: int | None = None
    garment_seed: int = 0  # the simulated garment generator's seed (catalog garments.sim_seed)
    shared: dict[str, Any] = field(default_factory=dict)

    def clock_s(self) -> float:
        """The rig's time base for host-side timestamps: the simulated World's clock when the rig has one (a real
        gripper among simulated sensors), else the host's monotonic clock (what real drivers stamp with)."""
        world = self.shared.get("world")
        return float(world.clock_s) if world is not None else time.monotonic()


def register(kind: str, driver: str) -> Callable[[Factory], Factory]:
    def wrap(factory: Factory) -> Factory:
        _FACTORIES[(kind, driver)] = factory
        return factory

    return wrap


def build_device(spec: DeviceSpec, context: RigContext) -> Any:
    """The device a rig file describes; an arm or a gripper behind the safety gate (the raw driver is private)."""
    driver = _build_driver(spec, context)
    limits = context.config.limits
    if spec.kind == "arm":
        return SafeArm(driver, context.config.workspace, limits)
    if spec.kind == "gripper":
        return SafeGripper(driver, limits)
    return driver


def _build_driver(spec: DeviceSpec, context: RigContext) -> Any:
    key = (spec.kind, spec.driver)
    if key not in _FACTORIES and spec.driver in DRIVER_MODULES:
        try:
            importlib.import_module(DRIVER_MODULES[spec.driver])
        except ImportError as exc:
            raise RigConfigError(
                f"devices.{spec.kind}: driver '{spec.driver}' needs a package that is not installed ({exc.name})"
            ) from None
    if key not in _FACTORIES:
        known = sorted(d for (k, d) in _FACTORIES if k == spec.kind) or sorted(DRIVER_MODULES)
        raise RigConfigError(f"devices.{spec.kind}: unknown driver '{spec.driver}'; known: {', '.join(known)}")
    return _FACTORIES[key](spec, context)


@dataclass
class Rig:
    """The four devices of one rig, arm and gripper behind the safety gate. Not yet connected."""

    config: RigConfig
    arm: SafeArm
    gripper: SafeGripper
    tactile: Any
    depth: Any
    context: RigContext

    def devices(self) -> dict[str, Any]:
        return {"arm": self.arm, "gripper": self.gripper, "tactile": self.tactile, "depth": self.depth}

    def connect(self) -> None:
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
    context = RigContext(config=config, seed=seed, garment_id=garment_id, garment_seed=garment_seed)
    built = {kind: build_device(config.devices[kind], context) for kind in DEVICE_KINDS}
    return Rig(
        config=config,
        arm=built["arm"],
        gripper=built["gripper"],
        tactile=built["tactile"],
        depth=built["depth"],
        context=context,
    )
