"""Our GelSight renderer vs taxim's own (its JAX backend on the CPU), on the same cloth height maps, one core.

taxim's renderer needs jax, which the project does not depend on, so it runs from a separate venv:
    python3 -m venv /tmp/taxim_venv && /tmp/taxim_venv/bin/pip install 'taxim[jax-cpu]'
    .venv/bin/python bench/bench_sim_taxim.py            # TAXIM_PYTHON=/other/python to point elsewhere
Both sides are pinned to CPU 0 (taskset) and time the same 640x480 height maps (best of 5 rounds); taxim
renders without shadows (closest to ours) and with them (its default).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import json  # noqa: E402
import shutil  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import textwrap  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from clothcli.sim.garments import generate_garment  # noqa: E402
from clothcli.sim.gelsight import OpticalModel, load_calibration  # noqa: E402
from clothcli.sim.learnability import held_fold  # noqa: E402
from clothcli.sim.press import build_press  # noqa: E402
from clothcli.sim.sensors import SimSensor, sensor_spec  # noqa: E402

cv2.setNumThreads(1)
N_MAPS, ROUNDS = 8, 5
AWAY_MM = 1.0  # taxim's height map: object distance above the gel's top; no contact where positive

TAXIM_SIDE = textwrap.dedent("""
    import json, sys, time
    import numpy as np
    from taxim import Taxim
    maps = np.load(sys.argv[1])["height_maps"]
    taxim = Taxim(backend="jax", device="cpu")
    out = {}
    for shadow in (False, True):
        for m in maps[:2]:
            taxim.render(m, with_shadow=shadow)  # compile
        best = min(_round(taxim, maps, shadow) for _ in range({rounds}))
        out["shadow" if shadow else "plain"] = best
    print(json.dumps(out))
""").replace("{rounds}", str(ROUNDS))
TAXIM_ROUND = textwrap.dedent("""
    def _round(taxim, maps, shadow):
        t0 = time.perf_counter()
        for m in maps:
            np.asarray(taxim.render(m, with_shadow=shadow))
        return (time.perf_counter() - t0) / len(maps)
""")


def cloth_indentations() -> list[np.ndarray]:
    optics = OpticalModel(load_calibration())
    maps = []
    for garment_id in range(N_MAPS):
        garment = generate_garment(0, garment_id)
        rng = np.random.default_rng([7, garment_id])
        press = build_press(garment, held_fold(garment, rng), optics.dome_mm, optics.mm_per_px, rng)
        maps.append(press.indentation(20.0))
    return maps


def main() -> None:
    taxim_python = os.environ.get("TAXIM_PYTHON", "/tmp/taxim_venv/bin/python")
    indentations = cloth_indentations()
    sensor = SimSensor(sensor_spec(0), OpticalModel(load_calibration()))
    rng = np.random.default_rng(0)
    for ind in indentations[:2]:
        sensor.render(ind, (1.0, 0.0), 0.05, rng)
    rounds = []
    for _ in range(ROUNDS):
        t0 = time.perf_counter()
        for ind in indentations:
            sensor.render(ind, (1.0, 0.0), 0.05, rng)
        rounds.append((time.perf_counter() - t0) / len(indentations))
    ours = min(rounds)
    print(f"ours (clothcli.sim, 640x480, markers + noise): {ours * 1e3:.1f} ms/frame")
    if not Path(taxim_python).exists():
        print(f"taxim side skipped: no {taxim_python} (see this script's docstring to make it)")
        return
    with tempfile.TemporaryDirectory() as tmp:
        # taxim's format: distance above the gel's highest point (mm), contact where <= 0
        height_maps = np.stack([np.where(ind > 0, -ind, AWAY_MM) for ind in indentations]).astype(np.float32)
        np.savez(Path(tmp) / "maps.npz", height_maps=height_maps)
        script = Path(tmp) / "taxim_side.py"
        script.write_text(TAXIM_ROUND + TAXIM_SIDE)
        pin = ["taskset", "-c", "0"] if shutil.which("taskset") else []
        env = {**os.environ, "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"}
        done = subprocess.run([*pin, taxim_python, str(script), str(Path(tmp) / "maps.npz")], capture_output=True,
                              text=True, env=env, check=False)
    if done.returncode != 0:
        print("taxim side failed:", done.stderr.strip().splitlines()[-1:] or done.returncode)
        sys.exit(1)
    taxim = json.loads(done.stdout.strip().splitlines()[-1])
    for name, seconds in taxim.items():
        print(f"taxim JAX CPU ({name}, 640x480): {seconds * 1e3:.1f} ms/frame -> ours is {seconds / ours:.1f}x faster")


if __name__ == "__main__":
    main()
