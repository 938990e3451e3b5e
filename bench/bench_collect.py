"""Collection benchmarks: candidate generation per depth frame, the iteration writer, software time per iteration.

    .venv/bin/python bench/bench_collect.py [--repeats N] [--iterations N]

1. candidates: depth frame (512×424, the simulated Kinect) → D_W grid → wrinkle candidates (target ≤ 10 ms);
2. writer: `write_iteration` of 640×480×3 GelSight frames at the default compression (target ≥ 300 frames/s);
3. iteration: whole simulated iterations on the default rig, split into the time spent inside the devices
   (the simulator rendering and "moving"; its clock is virtual, so no real waiting) and clothcli's own time
   (perception, choice, verdict, file write, catalog row).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def _median_ms(fn, repeats: int) -> tuple[float, float]:
    """(wall, CPU) milliseconds, medians. CPU time (all threads) shows the cost on a busy shared machine."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return 1e3 * float(np.median(wall)), 1e3 * float(np.median(cpu))


def sim_depth_frames(n: int) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """Depth images of simulated garments (the simulator's own renderer)."""
    from clothcli.rig.config import load_rig
    from clothcli.sim.depth_camera import DepthRenderer
    from clothcli.sim.garments import generate_garment
    from clothcli.sim.scene import build_scene

    p = load_rig().devices["depth"].params
    K, T = np.array(p["K"], float), np.array(p["T_cam_to_world"], float)
    renderer = DepthRenderer(K, T, p["width"], p["height"])
    frames = [renderer.render(build_scene(generate_garment(0, g), np.random.default_rng(g)),
                              np.random.default_rng(100 + g)) for g in range(n)]
    return frames, K, T


def bench_candidates(repeats: int) -> None:
    from clothcli.perception.candidates import wrinkle_candidates
    from clothcli.perception.world_frame import GridSpec, depth_to_world_grid
    from clothcli.rig.config import load_rig

    ws = load_rig().workspace
    spec = GridSpec.from_workspace(ws)
    frames, K, T = sim_depth_frames(8)
    per_frame, per_frame_cpu, counts = [], [], []
    for depth in frames:
        def step(depth=depth):
            grid = depth_to_world_grid(depth, K, T, spec)
            return wrinkle_candidates(grid, (ws.x_m, ws.y_m), 0.02)
        wall_ms, cpu_ms = _median_ms(step, repeats)
        per_frame.append(wall_ms)
        per_frame_cpu.append(cpu_ms)
        counts.append(len(step()))
    print(f"candidates: {np.median(per_frame):.2f} ms per 512x424 frame, {np.median(per_frame_cpu):.2f} ms CPU "
          f"(median over {len(frames)} garments x {repeats}; worst garment {max(per_frame):.2f} ms), "
          f"grid {spec.shape[1]}x{spec.shape[0]} cells at "
          f"{spec.resolution_mm} mm, {np.median(counts):.0f} candidates per frame  [target <= 10 ms]")


def gelsight_like_frames(n: int, height: int = 480, width: int = 640) -> tuple[np.ndarray, np.ndarray]:
    """A smooth lit background with noise and a growing textured press: compresses like real GelSight video."""
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    background = np.stack([90 + 50 * xx / width, 100 + 40 * yy / height, 120 + 0 * xx], -1)
    texture = 25 * np.sin(xx / 3.1) * np.sin(yy / 4.3)
    frames = np.empty((n, height, width, 3), np.uint8)
    for t in range(n):
        r = (t + 1) / n * 0.4 * height
        press = (((yy - height / 2) ** 2 + (xx - width / 2) ** 2) < r**2) * (40 + texture)
        frames[t] = np.clip(background + press[..., None] + rng.normal(0, 2.0, background.shape), 0, 255)
    return frames, np.clip(background, 0, 255).astype(np.uint8)


def bench_writer(repeats: int) -> None:
    from factories import make_record

    from clothcli.store.recording import DEFAULT_FRAME_CODEC, write_iteration

    frames, background = gelsight_like_frames(25)
    rec = make_record(n_frames=1)
    rec.frames_rgb, rec.background_rgb = frames, background
    rec.frame_time_s = np.arange(25) / 30.0
    rec.gripper_width_mm = np.linspace(30, 10, 25).astype(np.float32)
    rec.gripper_force_n = np.linspace(0, 20, 25).astype(np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        paths = iter(Path(tmp) / f"iter_{i:04d}.h5" for i in range(repeats + 2))
        ms, cpu_ms = _median_ms(lambda: write_iteration(next(paths), rec), repeats)
        size_mb = sum(p.stat().st_size for p in Path(tmp).glob("*.h5")) / (repeats + 1) / 1e6
    print(f"writer: {25 / (ms / 1e3):.0f} frames/s of 640x480x3 (25-frame iteration in {ms:.1f} ms, "
          f"{cpu_ms / 25:.1f} ms CPU per frame, frame codec "
          f"{DEFAULT_FRAME_CODEC}, {size_mb:.1f} MB per file, {25 * 640 * 480 * 3 / 1e6:.1f} MB raw)  "
          f"[target >= 300 frames/s]")


class _Timed:
    """Wraps a device and adds the wall time spent in its methods to a shared counter."""

    def __init__(self, inner, clock: list[float]):
        self._inner, self._clock = inner, clock

    def __getattr__(self, name):
        value = getattr(self._inner, name)
        if not callable(value):
            return value

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return value(*args, **kwargs)
            finally:
                self._clock[0] += time.perf_counter() - t0

        return timed


def bench_iterations(n: int) -> None:
    from clothcli.collect.policies import RandomPolicy
    from clothcli.collect.procedure import IterationContext, run_iteration
    from clothcli.collect.session import iteration_rng, store_iteration
    from clothcli.rig.config import load_rig
    from clothcli.rig.registry import build_rig
    from clothcli.store.catalog import Catalog

    rig = build_rig(load_rig(), seed=1, garment_id=3, garment_seed=0)
    device_s = [0.0]
    rig.arm._driver = _Timed(rig.arm._driver, device_s)
    rig.gripper._driver = _Timed(rig.gripper._driver, device_s)
    rig.tactile, rig.depth = _Timed(rig.tactile, device_s), _Timed(rig.depth, device_s)
    with tempfile.TemporaryDirectory() as tmp, Catalog.open(tmp) as catalog, rig:
        catalog.ensure_garment(3, source="sim", sim_seed=0)
        catalog.create_session("g0003-c-bench", 3, "collect", rig.config.name, 1, rig.tactile.sensor_id, n, {})
        ctx = IterationContext(3, "g0003-c-bench", rig.tactile.sensor_id, RandomPolicy())
        totals, devices, frames = [], [], 0
        for i in range(n):
            device_s[0] = 0.0
            t0 = time.perf_counter()
            rig.begin_iteration(i)
            rec = run_iteration(rig, i, ctx, iteration_rng(1, i))
            store_iteration(catalog, rec)
            totals.append(time.perf_counter() - t0)
            devices.append(device_s[0])
            frames += rec.n_frames
    own = np.array(totals) - np.array(devices)
    print(f"iteration: {1e3 * np.median(totals):.0f} ms per simulated iteration, of which simulator (devices) "
          f"{1e3 * np.median(devices):.0f} ms and clothcli's own {1e3 * np.median(own):.0f} ms "
          f"(median over {n}; {frames / n:.1f} frames per iteration)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--iterations", type=int, default=12)
    args = parser.parse_args()
    bench_candidates(args.repeats)
    bench_writer(max(3, args.repeats // 4))
    bench_iterations(args.iterations)


if __name__ == "__main__":
    main()
