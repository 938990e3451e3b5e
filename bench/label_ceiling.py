"""The benchmark's ceiling: how well would a perfect reading of the simulator's hidden physics predict the labels?

    .venv/bin/python bench/label_ceiling.py DATA [--model DATA/models/tactile] [--json ceiling.json]

On the model's own split, per property a multinomial logistic regression (the shortcut audit's) is trained on
the pool garments' hidden physical parameters, read from the simulator (`sim/garments.py`: thickness, relief
depth, fuzz, fibre length, compliance, stretch, yarn period, weave cover and openness, loft, wool content,
friction), and with `+ textile` also on the textile type, one example per garment. Printed: its accuracy on the
unseen garments, each garment weighted by its valid iterations there (as Table II counts them). No network
can be expected above these figures by a wide margin: the rest of each label is the simulator's
`LABEL_NOISE` and within-textile spread, which no touch can tell. A sim store only (garments with a seed).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from audit_shortcuts import fit_predict

from clothcli.learn.checkpoint import load_checkpoint, resolve_model_path
from clothcli.learn.datasets import collect_samples
from clothcli.learn.splits import Split
from clothcli.learn.train import labelled, partition
from clothcli.schema import load_schema
from clothcli.sim.garments import TEXTILES, Garment, generate_garment
from clothcli.store.catalog import Catalog

PHYSICS = ("log_thickness_mm", "log_amplitude_mm", "log_fuzz_mm", "fibre_mm", "compliance", "stretch",
           "log_period_mm", "cover", "openness", "loft", "wool_fraction", "friction")


def physics(g: Garment) -> list[float]:
    t = g.texture
    return [math.log(g.thickness_mm), math.log(t.amplitude_mm), math.log(t.fuzz_mm), t.fibre_mm, g.compliance,
            g.stretch, math.log(t.period_mm), g.cover, t.openness, g.loft, g.wool_fraction, g.friction]


def ceiling(root: Path, model_path: Path) -> dict:
    schema = load_schema()
    doc = load_checkpoint(model_path)
    split = Split.from_dict(doc["split"])
    with Catalog.open(root, create=False) as catalog:
        seeds = {int(g["garment_id"]): g.get("sim_seed") for g in catalog.garments()}
        samples = labelled(collect_samples(catalog, schema, "tactile"))
    if any(seeds.get(gid) is None for gid in split.test_garments + split.pool_garments):
        raise SystemExit("label_ceiling: not a simulated store (a garment has no sim seed)")
    weight = Counter(s.garment_id for s in partition(samples, split)["test"])
    textiles = sorted(TEXTILES)
    garments = {gid: generate_garment(int(seeds[gid]), gid) for gid in split.pool_garments + split.test_garments}
    pool = [gid for gid in split.pool_garments if gid in garments]
    test = [gid for gid in split.test_garments if weight[gid]]
    sets = {"physics": lambda g: physics(g),
            "physics + textile": lambda g: physics(g) + [float(g.textile == t) for t in textiles]}
    out: dict = {"n_pool_garments": len(pool), "n_unseen_garments": len(test), "unseen": {}}
    for name, feats in sets.items():
        x_pool = np.array([feats(garments[g]) for g in pool], np.float64)
        x_test = np.array([feats(garments[g]) for g in test], np.float64)
        w = np.array([weight[g] for g in test], np.float64)
        acc = {}
        for prop in schema.properties:
            y_pool = np.array([garments[g].labels[prop.key] for g in pool])
            y_test = np.array([garments[g].labels[prop.key] for g in test])
            pred = (np.full(len(test), y_pool[0]) if len(np.unique(y_pool)) < 2 else
                    fit_predict(x_pool, y_pool, [x_test], prop.n_classes)[0])
            acc[prop.key] = float(((pred == y_test) * w).sum() / w.sum())
        acc["mean"] = float(np.mean([acc[p.key] for p in schema.properties]))
        out["unseen"][name] = acc
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data", type=Path)
    parser.add_argument("--model", type=Path, default=None, help="default: DATA/models/tactile")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    result = ceiling(args.data, resolve_model_path(args.model or args.data / "models" / "tactile"))
    names = {p.key: p.name for p in load_schema().properties}
    sets = list(result["unseen"])
    print(f"{result['n_pool_garments']} pool garments, {result['n_unseen_garments']} unseen; accuracy on unseen "
          "garments (weighted by their valid iterations)")
    print(f"{'property':16s}" + "".join(f"{s:>20s}" for s in sets))
    for key in [*names, "mean"]:
        print(f"{names.get(key, 'Mean'):16s}" + "".join(f"{result['unseen'][s][key]:20.2f}" for s in sets))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
