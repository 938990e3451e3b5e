"""Rig files for the collection tests: the default simulated rig with a smaller GelSight image (fast) and
optional injected faults, written next to the test's data."""

from __future__ import annotations

from pathlib import Path

import yaml

from clothcli.rig.config import DEFAULT_RIG_PATH


def sim_rig_file(folder: Path, faults: dict[str, float] | None = None, tactile_size: tuple[int, int] = (160, 120),
                 procedure: dict | None = None, workspace: dict | None = None, name: str = "rig.yaml") -> Path:
    doc = yaml.safe_load(DEFAULT_RIG_PATH.read_text())
    doc["devices"]["tactile"]["width"], doc["devices"]["tactile"]["height"] = tactile_size
    doc["sim"]["faults"].update(faults or {})
    doc["procedure"].update(procedure or {})
    doc["workspace"].update(workspace or {})
    path = Path(folder) / name
    path.write_text(yaml.safe_dump(doc))
    return path
