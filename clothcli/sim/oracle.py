"""An oracle grasp on the world's own folds, for tests, benchmarks and figures of the simulator alone.

The collection procedure picks grip points from the depth image; this one cheats on purpose (it reads the
scene's fold list) so that the simulator can be exercised without the perception code.
"""

from __future__ import annotations

import math

import numpy as np

from clothcli.rig.protocols import Pose
from clothcli.sim.world import World


def oracle_grasp(world: World, fold_index: int = 0, force_limit_n: float = 20.0, speed_mm_s: float = 4.0,
                 max_frames: int = 60) -> tuple[list[np.ndarray], list[float], str]:
    """Grip across fold `fold_index` 12 mm below its top; (frames, forces, outcome kind)."""
    proc = world.config.procedure
    scene = world.scene
    fold = scene.folds[fold_index % len(scene.folds)]
    x, y = fold.centre_m
    top = float(scene.height_at(x, y))
    yaw = math.remainder(fold.direction_rad + math.pi / 2, math.pi)
    world.open_gripper(proc.open_width_mm, 100.0)
    world.move_arm(Pose(x, y, proc.safe_height_m, yaw), proc.approach_speed_m_s, proc.accel_m_s2)
    world.move_arm(Pose(x, y, max(top - proc.descent_below_top_m, proc.min_tcp_height_m), yaw),
                   proc.descent_speed_m_s, proc.accel_m_s2)
    world.begin_closure(speed_mm_s, force_limit_n)
    frames, forces = [], []
    for _ in range(max_frames):
        image, _ = world.tactile_frame()
        reading = world.gripper_reading()
        frames.append(image)
        forces.append(reading.force_n)
        if reading.blocked or not reading.moving:
            break
    kind = world.closure.outcome.kind
    world.open_gripper(proc.open_width_mm, 100.0)
    return frames, forces, kind
