"""The simulated devices' fields in a rig file (`driver: sim`), one config dataclass per device kind.

Shared by the World (which renders what the simulated GelSight and depth camera see, at their configured size)
and by sim/devices.py, which registers the four simulated drivers with these. A device of another driver in
a mixed rig leaves the World at these defaults.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from clothcli.rig.config import RigConfig
from clothcli.rig.driver_config import INTRINSICS, RIGID, FieldRef, parse_driver_config, setting
from clothcli.sim.gelsight import SENSORS

SIM_DRIVER = "sim"
KINECT2_K = [[365.0, 0.0, 256.0], [0.0, 365.0, 212.0], [0.0, 0.0, 1.0]]  # Kinect 2 depth, ~70 x 60 degrees
# the paper's Kinect 2: 1 m above the table, tilted 23.5 degrees, the optical axis through the world origin
KINECT2_T_CAM_TO_WORLD = [[1.0, 0.0, 0.0, 0.0], [0.0, -0.917060, 0.398749, -0.434812],
                          [0.0, -0.398749, -0.917060, 1.0], [0.0, 0.0, 0.0, 1.0]]


def _read_model(value: Any, ref: FieldRef) -> str:
    if value not in SENSORS:
        raise ref.error(f"{value!r} is not a simulated GelSight; expected one of {', '.join(SENSORS)}")
    return value


@dataclass(frozen=True)
class SimArmConfig:
    """Simulated UR5 arm over the shared World (no fields)."""


@dataclass(frozen=True)
class SimGripperConfig:
    """Simulated WSG 50 gripper over the shared World (no fields)."""


@dataclass(frozen=True)
class SimTactileConfig:
    """Simulated GelSight, rendered on a real sensor's calibration (taxim's)."""

    model: str = setting("gelsight", doc="whose real calibration: " + " | ".join(SENSORS), read=_read_model,
                         type_text=" | ".join(SENSORS))
    fps: float = setting(30.0, unit="Hz", doc="frame rate (of the World's virtual clock)", positive=True)
    width: int = setting(640, unit="px", doc="rendered frame width", minimum=1)
    height: int = setting(480, unit="px", doc="rendered frame height", minimum=1)


@dataclass(frozen=True)
class SimDepthConfig:
    """Simulated depth camera (the paper's Kinect 2), rendered from the garment on the table."""

    width: int = setting(512, unit="px", doc="depth image width (Kinect 2: 512)", minimum=1)
    height: int = setting(424, unit="px", doc="depth image height (Kinect 2: 424)", minimum=1)
    K: np.ndarray = setting(doc="intrinsics [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]", unit="px", matrix=INTRINSICS,
                            factory=lambda: np.array(KINECT2_K))
    T_cam_to_world: np.ndarray = setting(doc="camera (OpenCV axes) to world", unit="m", matrix=RIGID,
                                         factory=lambda: np.array(KINECT2_T_CAM_TO_WORLD))
    rgb: bool = setting(False, doc="also a shaded colour image registered to the depth (it costs)")


SIM_CONFIGS: dict[str, type] = {"arm": SimArmConfig, "gripper": SimGripperConfig, "tactile": SimTactileConfig,
                                "depth": SimDepthConfig}


def sim_device_config(config: RigConfig, kind: str) -> Any:
    """The rig's simulated device of this kind as its config, or the defaults where that device is not simulated."""
    spec = config.devices.get(kind)
    cls = SIM_CONFIGS[kind]
    if spec is None or spec.driver != SIM_DRIVER:
        return cls()
    return parse_driver_config(cls, spec.params, driver=SIM_DRIVER, at=f"rig file {config.path}: devices.{kind}",
                               rig_dir=None)
