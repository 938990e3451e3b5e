"""Simulator speed: GelSight render per 640x480 frame, and a whole simulated iteration (one core).

Run: .venv/bin/python bench/bench_sim.py   (prints the figures; the machine should be quiet)
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from clothcli.rig.config import load_rig  # noqa: E402
from clothcli.sim.oracle import oracle_grasp  # noqa: E402
from clothcli.sim.world import World  # noqa: E402

cv2.setNumThreads(1)


def main() -> None:
    world = World(load_rig(), 3, 0, 0)
    frames, _, kind = oracle_grasp(world, 0)  # warm up, builds the press geometry
    world.begin_iteration(1)
    oracle_grasp(world, 0)
    world.begin_closure(4.0, 20.0)
    press_force = 12.0
    if world.closure.outcome.kind == "miss":
        print("fold missed; pick another")
    from clothcli.sim.press import build_press
    sensor = world.sensor
    press = build_press(world.garment, world.closure.outcome, sensor.optics.dome_mm, sensor.optics.mm_per_px,
                        np.random.default_rng(0))
    ind = press.indentation(press_force)
    rng = np.random.default_rng(1)
    n = 30
    t0 = time.perf_counter()
    for _ in range(n):
        sensor.render(ind, press.shear_dir, 0.1, rng)
    per_frame = (time.perf_counter() - t0) / n
    print(f"GelSight render 640x480 (contact share {float((ind > 0).mean()):.2f}): {per_frame * 1e3:.1f} ms/frame")
    times, counts = [], []
    for it in range(2, 8):
        t0 = time.perf_counter()
        world.begin_iteration(it)
        world.depth_image()
        frames, _, kind = oracle_grasp(world, it)
        times.append(time.perf_counter() - t0)
        counts.append(len(frames))
    print(f"whole iteration (scene, depth, physics, all frames): median {np.median(times):.3f} s "
          f"for {int(np.median(counts))} frames (min {min(times):.3f} s)")


if __name__ == "__main__":
    main()
