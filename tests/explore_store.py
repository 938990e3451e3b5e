"""A tiny simulated benchmark for the exploration tests: four garments collected on the simulated rig
(160x120 GelSight), a compact tactile and a compact depth model trained on it for one epoch.

Built once per test session (the collection and the two trainings are the expensive part); each test
works on its own copy, since explorations add sessions to the catalog.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from collect_rigs import sim_rig_file

from clothcli.cli.app import run
from clothcli.collect.session import collect, new_plan
from clothcli.store.catalog import Catalog

GARMENTS = (1, 2, 3, 4)
ITERATIONS = 3


@dataclass(frozen=True)
class ExploreStore:
    root: Path
    rig: Path
    tactile: Path
    depth: Path

    def copy(self, dest: Path) -> ExploreStore:
        shutil.copytree(self.root, dest / "data")
        return ExploreStore(dest / "data", self.rig, self.tactile, self.depth)


def build_explore_store(folder: Path) -> ExploreStore:
    rig = sim_rig_file(folder)
    root = folder / "data"
    with Catalog.open(root) as catalog:
        for gid in GARMENTS:
            collect(catalog, new_plan(gid, ITERATIONS, rig, seed=100 + gid), garment_seed=7)
    models = folder / "models"
    for network in ("tactile", "depth"):
        code = run(["--data", str(root), "train", network, "--epochs", "1", "--workers", "0", "--batch", "8",
                    "--device", "cpu", "--out", str(models / network)])
        assert code == 0
    return ExploreStore(root, rig, models / "tactile" / "model.pt", models / "depth" / "model.pt")


def shared_store(tmp_path_factory) -> ExploreStore:  # noqa: ANN001 - pytest's TempPathFactory
    """The session's store, built by whichever test module asks first."""
    folder = tmp_path_factory.getbasetemp() / "explore_store"
    done = folder / "built"
    if not done.exists():
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir(parents=True)
        build_explore_store(folder)
        done.touch()
    models = folder / "models"
    return ExploreStore(folder / "data", folder / "rig.yaml", models / "tactile" / "model.pt",
                        models / "depth" / "model.pt")
