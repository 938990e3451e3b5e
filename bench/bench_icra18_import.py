"""ICRA18 import throughput on a generated copy of the dataset (real mp4 / npz files, as tests/icra18_fixture.py).

    .venv/bin/python bench/bench_icra18_import.py [--cloths N] [--trials N] [--jobs 1 2 ...]

Prints, per --jobs value, trials per second for a fresh import of the folder and of the .tar, and the time of
a second (idempotent) import that only checks what is there. The fixture's GelSight frames are small
(64×48, 12 frames), so the figures are dominated by the per-trial fixed costs (npz, D_W grid, patch, HDF5
write, catalog row); real videos add their decode time.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))


def main() -> None:
    from icra18_fixture import write_icra18_fixture, write_icra18_tar

    from clothcli.importers.icra18 import Icra18Importer
    from clothcli.schema import load_schema
    from clothcli.store.catalog import Catalog

    ap = argparse.ArgumentParser()
    ap.add_argument("--cloths", type=int, default=4)
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    schema = load_schema()
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        cloths = tuple(range(1, args.cloths + 1))
        fx = write_icra18_fixture(tmp_path / "ds", train_cloths=cloths[:-1], test_cloths=cloths[-1:],
                                  trials_per_cloth=args.trials, broken=False)
        tar = write_icra18_tar(fx.root, tmp_path / "Data_ICRA18.tar")
        n = len(fx.good)
        print(f"{n} trials ({args.cloths} cloths x {args.trials}); GelSight 64x48 x 12 frames; depth 512x424")
        for jobs in args.jobs:
            for name, source in (("folder", fx.root), ("tar", tar)):
                store = tmp_path / f"store-{name}-{jobs}"
                with Catalog.open(store) as cat:
                    t0 = time.perf_counter()
                    report = Icra18Importer(cat, schema).run(source, jobs=jobs)
                    fresh_s = time.perf_counter() - t0
                    t0 = time.perf_counter()
                    again = Icra18Importer(cat, schema).run(source, jobs=jobs)
                    again_s = time.perf_counter() - t0
                assert report.imported == n and again.imported == 0
                print(f"jobs {jobs} {name:6s}: {n / fresh_s:6.1f} trials/s fresh ({fresh_s:.2f} s), "
                      f"re-import {again_s * 1000:.0f} ms")


if __name__ == "__main__":
    main()
