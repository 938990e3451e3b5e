"""Which codec for GelSight frames: stored size, write and read time per frame, on REAL sensor frames.

The frames are the 48 real GelSight presses (640x480) and the real no-contact frame that the `taxim`
package ships (calib/gelsight/dataPack.npz). Each codec writes them one frame per chunk (the recording
layout) and reads them back one frame at a time, as a DataLoader does. `hdf5plugin` filters are measured
when that package is installed (`pip install hdf5plugin`); they are not a clothcli dependency.

    .venv/bin/python bench/bench_codec.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
import zlib
from pathlib import Path

import h5py
import numpy as np
from rich.console import Console
from rich.table import Table


def real_frames() -> np.ndarray:
    import taxim

    pack = Path(taxim.__file__).parent / "calib" / "gelsight" / "dataPack.npz"
    with np.load(pack, allow_pickle=False) as data:
        return np.concatenate([data["f0"][None], data["imgs"]])


def sim_frames(n: int = 16) -> np.ndarray:
    """Frames of the simulated GelSight (640x480) through one press, blank to full force."""
    from clothcli.rig.config import load_rig
    from clothcli.sim.oracle import oracle_grasp
    from clothcli.sim.press import build_press
    from clothcli.sim.world import World

    world = World(load_rig(), 3, 0, 0)
    world.begin_iteration(1)
    oracle_grasp(world, 0)
    world.begin_closure(4.0, 20.0)
    sensor = world.sensor
    press = build_press(world.garment, world.closure.outcome, sensor.optics.dome_mm, sensor.optics.mm_per_px,
                        np.random.default_rng(0))
    rng = np.random.default_rng(1)
    frames = [sensor.blank(rng)] + [sensor.render(press.indentation(f), press.shear_dir, 0.1, rng)
                                    for f in np.linspace(1.0, 20.0, n - 1)]
    return np.stack([np.asarray(f, np.uint8) for f in frames])


def codecs() -> dict[str, dict]:
    out: dict[str, dict] = {
        "none": {},
        "fletcher32 checksum only": {"fletcher32": True},
        "lzf (h5py built-in)": {"compression": "lzf"},
        "deflate 1": {"compression": "gzip", "compression_opts": 1},
        "deflate 4": {"compression": "gzip", "compression_opts": 4},
        "deflate 6": {"compression": "gzip", "compression_opts": 6},
        "shuffle + deflate 1": {"compression": "gzip", "compression_opts": 1, "shuffle": True},
    }
    try:
        import hdf5plugin
    except ImportError:
        return out
    out["plugin: LZ4"] = dict(hdf5plugin.LZ4())
    out["plugin: Zstd 1"] = dict(hdf5plugin.Zstd(clevel=1))
    out["plugin: Blosc lz4 + shuffle"] = dict(hdf5plugin.Blosc(cname="lz4", clevel=5, shuffle=hdf5plugin.Blosc.SHUFFLE))
    out["plugin: Blosc zstd 1 + bitshuffle"] = dict(hdf5plugin.Blosc(cname="zstd", clevel=1,
                                                                     shuffle=hdf5plugin.Blosc.BITSHUFFLE))
    out["plugin: Blosc2 zstd 1"] = dict(hdf5plugin.Blosc2(cname="zstd", clevel=1))
    return out


def measure(frames: np.ndarray, options: dict, folder: Path, repeats: int) -> tuple[float, float, float]:
    """(stored / raw, write ms per frame, read ms per frame); best of `repeats`."""
    t, h, w, c = frames.shape
    write_ms, read_ms = [], []
    size = 0
    for r in range(repeats):
        path = folder / f"c{r}.h5"
        t0 = time.perf_counter()
        with h5py.File(path, "w") as f:
            ds = f.create_dataset("frames", shape=frames.shape, dtype=np.uint8, chunks=(1, h, w, c), **options)
            for i in range(t):
                ds[i] = frames[i]
        write_ms.append(1000 * (time.perf_counter() - t0) / t)
        size = os.path.getsize(path)
        with h5py.File(path, "r") as f:
            ds = f["frames"]
            t0 = time.perf_counter()
            for i in range(t):
                ds[i]
            read_ms.append(1000 * (time.perf_counter() - t0) / t)
        path.unlink()
    return size / frames.nbytes, min(write_ms), min(read_ms)


def isal_read_ms(frames: np.ndarray, folder: Path, repeats: int) -> float:
    """Deflate-1 chunks read raw (read_direct_chunk) and inflated by ISA-L: what clothcli could do itself."""
    from isal import isal_zlib

    t, h, w, c = frames.shape
    path = folder / "isal.h5"
    with h5py.File(path, "w") as f:
        ds = f.create_dataset("frames", shape=frames.shape, dtype=np.uint8, chunks=(1, h, w, c),
                              compression="gzip", compression_opts=1)
        for i in range(t):
            ds.id.write_direct_chunk((i, 0, 0, 0), zlib.compress(frames[i].tobytes(), 1))
    best = float("inf")
    with h5py.File(path, "r") as f:
        ds = f["frames"]
        for _ in range(repeats):
            t0 = time.perf_counter()
            for i in range(t):
                _, blob = ds.id.read_direct_chunk((i, 0, 0, 0))
                np.frombuffer(isal_zlib.decompress(blob), np.uint8).reshape(h, w, c)
            best = min(best, 1000 * (time.perf_counter() - t0) / t)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    for label, frames in (("real", real_frames()), ("simulated", sim_frames())):
        _table(label, frames, args.repeats)


def _table(label: str, frames: np.ndarray, repeats: int) -> None:
    table = Table("codec", "stored / raw", "write ms/frame", "read ms/frame", "read frames/s", "plain h5py reads it",
                  title=f"{len(frames)} {label} GelSight frames, {frames.shape[2]}x{frames.shape[1]} "
                  f"({frames[0].nbytes / 1e6:.2f} MB raw each), one frame per chunk")
    with tempfile.TemporaryDirectory() as tmp:
        for name, options in codecs().items():
            ratio, wms, rms = measure(frames, options, Path(tmp), repeats)
            plain = "no (needs hdf5plugin)" if name.startswith("plugin") else "yes"
            if name.startswith("lzf"):
                plain = "yes (h5py; other HDF5 tools need the lzf filter)"
            table.add_row(name, f"{ratio:.2f}", f"{wms:.2f}", f"{rms:.2f}", f"{1000 / rms:.0f}", plain)
        rms = isal_read_ms(frames, Path(tmp), repeats)
        table.add_row("deflate 1, read by ISA-L (direct chunk)", "", "", f"{rms:.2f}", f"{1000 / rms:.0f}", "yes")
    Console().print(table)


if __name__ == "__main__":
    main()
