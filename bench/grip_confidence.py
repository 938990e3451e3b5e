"""Does the tactile network's confidence tell a poor grip from a good one? (Table III's AUROC, offline.)

    .venv/bin/python bench/grip_confidence.py DATA [--model DATA/models/tactile] [--set unseen|seen|all]
                                               [--json FILE]

Every collected iteration with automatic contact of the chosen garments (default: the model's unseen ones)
is predicted as `explore` predicts a trial (calibrated probabilities). Its confidence under the two stop rules
(`explore/decision.py`): `washing`, the washing method's top probability discounted by P(good data) where the
model has a grip-quality head, and `good-data`, P(good data) itself (the grip judge's, `learn/grip_judge.py`, where
the model file holds one). Printed: the AUROC of the washing confidence for good against poor grips
(the simulator's `x_sim_grip_quality`; never read by training), the same within each garment (mean over
garments that have both), per poor cause, and the share of each kind that reaches the stop threshold; then
the AUROC of P(good) (the good-data rule's confidence), and the share of each kind it stops on; and the AUROC of
the undiscounted top probability (the paper's confidence); and what a poor grip costs: per grip kind (good, poor
and each cause, no contact, whose iterations are predicted too) the share of the labelled properties the network
gets right. The offline twin of `explore --evaluate`'s last line,
without exploring (minutes instead of a quarter hour); its grips are the random collection grips, not the depth
network's.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from clothcli.explore.decision import confidence
from clothcli.learn.calibration import auroc
from clothcli.learn.checkpoint import load_checkpoint, resolve_model_path
from clothcli.learn.infer import CONFIDENCE_PROPERTY, CONFIDENCE_THRESHOLD, load_model, predict_iteration
from clothcli.learn.options import GRIP_HEAD
from clothcli.learn.splits import Split
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog
from clothcli.store.recording import open_iteration


def _quality(path: Path) -> str:
    with open_iteration(path) as h5:
        value = h5.attrs.get("x_sim_grip_quality", "")
    return (value.decode() if isinstance(value, bytes) else str(value)) or "good"


def _share_right(probs: dict[str, np.ndarray], labels: dict[str, int]) -> float | None:
    """The share of the garment's labelled properties this prediction gets right."""
    hits = [int(np.argmax(probs[k])) == int(v) for k, v in labels.items() if k in probs]
    return float(np.mean(hits)) if hits else None


def _accuracy_by_grip(kinds: list[tuple[str, float | None]]) -> dict[str, tuple[float, int]]:
    """(grip kind, share right) per iteration → kind → (mean share right, iterations); a poor grip counts
    under 'poor' and under each of its causes."""
    groups: dict[str, list[float]] = {}
    for kind, right in kinds:
        if right is None:
            continue
        names = [kind] if kind in ("good", "no contact") else ["poor", *kind.split("+")]
        for name in names:
            groups.setdefault(name, []).append(right)
    return {name: (float(np.mean(v)), len(v)) for name, v in sorted(groups.items())}


def measure(root: Path, model_path: Path, which: str) -> dict:
    model = load_model(model_path)
    split = Split.from_dict(load_checkpoint(model_path)["split"])
    test = set(split.test_garments)
    schema = load_schema()
    rows, kinds = [], []
    with Catalog.open(root, create=False, readonly=True) as catalog:
        labels_of = {g: catalog.labels(g, schema) for g in {r.garment_id for r in catalog.iterations()}}
        for row in catalog.iterations(kinds=("collect",)):
            unseen = row.garment_id in test
            if (which == "unseen" and not unseen) or (which == "seen" and unseen) or row.n_frames <= 0:
                continue
            path = catalog.iteration_path(row)
            probs = predict_iteration(model, path).probabilities()
            quality = _quality(path) if row.contact else "no contact"
            kinds.append((quality, _share_right(probs, labels_of[row.garment_id])))
            if not row.contact:
                continue
            rows.append((row.garment_id, confidence(probs), quality,
                         float(probs[GRIP_HEAD][1]) if GRIP_HEAD in probs else None,
                         float(np.max(probs[CONFIDENCE_PROPERTY]))))
    conf = np.array([r[1] for r in rows])
    good = np.array([r[2] == "good" for r in rows])
    garments = np.array([r[0] for r in rows])
    p_good = None if not rows or rows[0][3] is None else np.array([r[3] for r in rows])
    raw = np.array([r[4] for r in rows])
    within = [auroc(conf[garments == g], good[garments == g]) for g in sorted(set(garments.tolist()))]
    within = [a for a in within if a is not None]
    causes: dict[str, float | None] = {}
    causes_p_good: dict[str, float | None] = {}
    for cause in sorted({c for r in rows if r[2] != "good" for c in r[2].split("+")}):
        poor = np.array([cause in r[2].split("+") for r in rows])
        keep = good | poor
        causes[cause] = auroc(conf[keep], good[keep])
        causes_p_good[cause] = None if p_good is None else auroc(p_good[keep], good[keep])
    return {"set": which, "contact_iterations": len(rows), "poor": int((~good).sum()),
            "auroc": auroc(conf, good), "auroc_p_good": None if p_good is None else auroc(p_good, good),
            "auroc_undiscounted": auroc(raw, good), "auroc_within_garment": float(np.mean(within)) if within else None,
            "garments_with_both": len(within), "auroc_by_cause": causes, "auroc_p_good_by_cause": causes_p_good,
            "mean_confidence_good": float(conf[good].mean()) if good.any() else None,
            "mean_confidence_poor": float(conf[~good].mean()) if (~good).any() else None,
            "confident_good": float((conf[good] >= CONFIDENCE_THRESHOLD).mean()) if good.any() else None,
            "confident_poor": float((conf[~good] >= CONFIDENCE_THRESHOLD).mean()) if (~good).any() else None,
            "good_data_stops_good": None if p_good is None or not good.any() else
            float((p_good[good] >= CONFIDENCE_THRESHOLD).mean()),
            "good_data_stops_poor": None if p_good is None or not (~good).any() else
            float((p_good[~good] >= CONFIDENCE_THRESHOLD).mean()),
            "accuracy_by_grip": _accuracy_by_grip(kinds)}


def _fmt(v) -> str:
    return "–" if v is None else (f"{v:.2f}" if isinstance(v, float) else str(v))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--set", dest="which", choices=("unseen", "seen", "all"), default="unseen")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args(argv)
    try:
        model_path = resolve_model_path(args.model or args.data / "models" / "tactile")
        result = measure(args.data, model_path, args.which)
    except Exception as exc:  # one line, like the CLI
        print(f"error: {exc}", file=sys.stderr)
        return 1
    result["model"] = str(model_path)
    for key, value in result.items():
        if key in ("auroc_by_cause", "auroc_p_good_by_cause"):
            print(f"{key}: " + ", ".join(f"{c} {_fmt(a)}" for c, a in value.items()))
        elif key == "accuracy_by_grip":
            print(f"{key}: " + ", ".join(f"{c} {_fmt(a)} ({n})" for c, (a, n) in value.items()))
        else:
            print(f"{key}: {_fmt(value)}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
