"""Simulator speed: GelSight render per 640x480 frame, and a whole simulated iteration, on one core.

Run: .venv/bin/python bench/bench_sim.py   (prints the figures; best of several rounds, wall and CPU time,
because the machine may be shared: the CPU time of this one-threaded process is the one-core figure)
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import time  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from clothcli.rig.config import load_rig  # noqa: E402
from clothcli.sim.oracle import oracle_grasp  # noqa: E402
from clothcli.sim.press import build_press  # noqa: E402
from clothcli.sim.world import World  # noqa: E402

cv2.setNumThreads(1)
ROUNDS = 5


def best_of(fn, n: int) -> tuple[float, float]:
    """(best wall, best CPU) seconds per call over ROUNDS rounds of n calls."""
    walls, cpus = [], []
    for _ in range(ROUNDS):
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(n):
            fn()
        walls.append((time.perf_counter() - w0) / n)
        cpus.append((time.process_time() - c0) / n)
    return min(walls), min(cpus)


def main() -> None:
    world = World(load_rig(), 3, 0, 0)
    world.begin_iteration(1)
    oracle_grasp(world, 0)  # warm up: builds the sensor's tables
    world.begin_closure(4.0, 20.0)
    sensor = world.sensor
    press = build_press(world.garment, world.closure.outcome, sensor.optics.dome_mm, sensor.optics.mm_per_px,
                        np.random.default_rng(0))
    indentation = press.indentation(12.0)
    rng = np.random.default_rng(1)
    wall, cpu = best_of(lambda: sensor.render(indentation, press.shear_dir, 0.1, rng), 20)
    share = float((indentation > 0).mean())
    print(f"GelSight render 640x480, contact frame (contact share {share:.2f}): "
          f"{wall * 1e3:.1f} ms wall, {cpu * 1e3:.1f} ms CPU per frame")
    wall, cpu = best_of(lambda: sensor.blank(rng), 20)
    print(f"GelSight render 640x480, blank frame: {wall * 1e3:.1f} ms wall, {cpu * 1e3:.1f} ms CPU per frame")
    walls, cpus, counts = [], [], []
    for it in range(2, 2 + 3 * ROUNDS):
        w0, c0 = time.perf_counter(), time.process_time()
        world.begin_iteration(it)
        world.depth_image()
        frames, _, _ = oracle_grasp(world, it)
        walls.append(time.perf_counter() - w0)
        cpus.append(time.process_time() - c0)
        counts.append(len(frames))
    print(f"whole iteration (scene, depth image, physics, all frames; median {int(np.median(counts))} frames): "
          f"median {np.median(walls):.3f} s wall / {np.median(cpus):.3f} s CPU, best {min(walls):.3f} s wall")


if __name__ == "__main__":
    main()
