"""Shortcut audit: can a few numbers that are not the touch itself match the tactile network?

    .venv/bin/python bench/audit_shortcuts.py DATA [--model DATA/models/tactile] [--cnn t2.json]
                                              [--json audit.json] [--markdown audit.md]

On the model's own split (its train / seen / unseen iterations, as `eval` uses them) a multinomial
logistic regression per property is trained on
  (a) non-image scalars: frame count, peak force, final width (what the gripper alone reports);
  (b) simple image statistics of the max-contact frame minus the background: per-channel mean and spread,
      mean absolute change, the changed share at two thresholds, the changed region's centroid row and
      extent, mean gradient at a quarter of the resolution;
  (c) both;
and its seen / unseen accuracy is printed beside the majority-class rate and, with `--cnn` (the JSON of
`clothcli eval --json`), the networks'. A benchmark where (a)-(c) match the network rewards something other
than reading the touch. The simulator's ground truth (`x_sim_*`) is never used as a feature.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from clothcli.learn.checkpoint import load_checkpoint, resolve_model_path
from clothcli.learn.datasets import MISSING, collect_samples
from clothcli.learn.grip_judge import change_stats
from clothcli.learn.splits import Split
from clothcli.learn.train import labelled, partition
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog
from clothcli.store.recording import open_iteration, read_iteration

SCALARS = ("frame_count", "peak_force_n", "final_width_mm")
IMAGE_STATS = ("mean_r", "mean_g", "mean_b", "sd_r", "sd_g", "sd_b", "mean_abs", "changed_30", "changed_60",
               "centroid_row", "extent_rows", "extent_cols", "gradient_q")
FEATURE_SETS = {"scalars": SCALARS, "image stats": IMAGE_STATS, "both": SCALARS + IMAGE_STATS}
L2 = 1e-2  # ridge penalty on the standardised features


def image_stats(frame: np.ndarray, background: np.ndarray) -> list[float]:
    diff = frame.astype(np.float32) - background.astype(np.float32)
    h, w = diff.shape[:2]
    grey = cv2.resize(diff.mean(axis=2), (max(w // 4, 1), max(h // 4, 1)), interpolation=cv2.INTER_AREA)
    return change_stats(diff, grey)


def features(root: Path, rel_path: str) -> list[float]:
    rec = read_iteration(root / rel_path, frames=False)
    n = int(len(rec.frame_time_s))
    force = np.asarray(rec.gripper_force_n, np.float64)
    width = np.asarray(rec.gripper_width_mm, np.float64)
    index = int(rec.attrs.get("max_contact_index", n - 1))
    with open_iteration(root / rel_path) as h5:
        frame = h5["gelsight/frames"][min(max(index, 0), n - 1)]
        background = h5["gelsight/background"][()]
    scalars = [float(n), float(np.nanmax(force)) if force.size else 0.0, float(width[-1]) if width.size else 0.0]
    return [np.nan_to_num(v) for v in scalars + image_stats(frame, background)]


def fit_predict(x_train: np.ndarray, y_train: np.ndarray, x_eval: list[np.ndarray], n_classes: int
                ) -> list[np.ndarray]:
    """Multinomial logistic regression (L-BFGS, ridge on standardised features) → predicted classes."""
    mean, sd = x_train.mean(0), x_train.std(0) + 1e-9
    xt = torch.tensor((x_train - mean) / sd, dtype=torch.float64)
    yt = torch.tensor(y_train, dtype=torch.int64)
    weight = torch.zeros(xt.shape[1], n_classes, dtype=torch.float64, requires_grad=True)
    bias = torch.zeros(n_classes, dtype=torch.float64, requires_grad=True)
    opt = torch.optim.LBFGS([weight, bias], max_iter=100, tolerance_grad=1e-6, line_search_fn="strong_wolfe")

    def closure() -> torch.Tensor:
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(xt @ weight + bias, yt) + L2 * (weight ** 2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    with torch.no_grad():
        return [((torch.tensor((x - mean) / sd, dtype=torch.float64) @ weight + bias).argmax(1).numpy()
                 if len(x) else np.zeros(0, np.int64)) for x in x_eval]


@dataclass
class Audit:
    counts: dict[str, int]
    names: dict[str, str]
    majority: dict[str, dict[str, float | None]]  # set → key → majority rate of that set
    accuracy: dict[str, dict[str, dict[str, float | None]]]  # feature set → set → key → accuracy


def _accuracy(pred: np.ndarray, y: np.ndarray) -> float | None:
    return float((pred == y).mean()) if len(y) else None


def run_audit(root: Path, model_path: Path) -> Audit:
    schema = load_schema()
    doc = load_checkpoint(model_path)
    with Catalog.open(root, create=False) as catalog:
        samples = labelled(collect_samples(catalog, schema, "tactile"))
    parts = partition(samples, Split.from_dict(doc["split"]))
    x = {role: np.array([features(root, s.path) for s in parts[role]], np.float64).reshape(-1, len(SCALARS)
                                                                                            + len(IMAGE_STATS))
         for role in ("train", "val", "test")}
    y = {role: np.array([s.targets for s in parts[role]], np.int64).reshape(-1, len(schema.properties))
         for role in ("train", "val", "test")}
    names = {p.key: p.name for p in schema.properties}
    audit = Audit({r: len(v) for r, v in parts.items()}, names, {"seen": {}, "unseen": {}},
                  {name: {"seen": {}, "unseen": {}} for name in FEATURE_SETS})
    for j, prop in enumerate(schema.properties):
        keep = {role: y[role][:, j] != MISSING for role in y}
        for set_name, role in (("seen", "val"), ("unseen", "test")):
            t = y[role][keep[role], j]
            audit.majority[set_name][prop.key] = (float(np.bincount(t).max() / len(t)) if len(t) else None)
        for name, cols in FEATURE_SETS.items():
            idx = [(SCALARS + IMAGE_STATS).index(c) for c in cols]
            xt, yt = x["train"][keep["train"]][:, idx], y["train"][keep["train"], j]
            if len(np.unique(yt)) < 2:  # one class in training: the regression can only say it
                preds = [np.full(int(keep[r].sum()), int(yt[0]) if len(yt) else 0) for r in ("val", "test")]
            else:
                preds = fit_predict(xt, yt, [x[r][keep[r]][:, idx] for r in ("val", "test")], prop.n_classes)
            audit.accuracy[name]["seen"][prop.key] = _accuracy(preds[0], y["val"][keep["val"], j])
            audit.accuracy[name]["unseen"][prop.key] = _accuracy(preds[1], y["test"][keep["test"], j])
    return audit


def _mean(values) -> float | None:  # noqa: ANN001
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def _fmt(v: float | None) -> str:
    return "–" if v is None else f"{v:.2f}"


def cnn_columns(path: Path | None) -> list[tuple[str, dict[str, dict[str, float | None]]]]:
    """(column name, set → key → accuracy) for each tactile model of an `eval --json` file."""
    if path is None:
        return []
    out = []
    for model in json.loads(Path(path).read_text()):
        if model.get("network") == "depth":
            continue
        acc = {s: {h["key"]: h["accuracy"] for h in model["scores"][s]} for s in ("seen", "unseen")}
        out.append((f"CNN {model['input']}", acc))
    return out


def to_markdown(audit: Audit, cnn: list[tuple[str, dict]]) -> str:
    columns: list[tuple[str, dict]] = [(f"LR {name}", audit.accuracy[name]) for name in FEATURE_SETS] + cnn
    header = ["Property", "Majority seen", "Majority unseen"]
    for name, _ in columns:
        header += [f"{name} seen", f"{name} unseen"]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for key, prop_name in audit.names.items():
        row = [prop_name, _fmt(audit.majority["seen"][key]), _fmt(audit.majority["unseen"][key])]
        for _, acc in columns:
            row += [_fmt(acc["seen"].get(key)), _fmt(acc["unseen"].get(key))]
        lines.append("| " + " | ".join(row) + " |")
    mean = ["Mean", _fmt(_mean(audit.majority["seen"].values())), _fmt(_mean(audit.majority["unseen"].values()))]
    for _, acc in columns:
        mean += [_fmt(_mean(acc["seen"].values())), _fmt(_mean(acc["unseen"].values()))]
    lines.append("| " + " | ".join(mean) + " |")
    best = max(_mean(audit.accuracy[name]["unseen"].values()) or 0.0 for name in FEATURE_SETS)
    lines.append("")
    lines.append(f"{audit.counts['train']} train / {audit.counts['val']} seen / {audit.counts['test']} unseen "
                 f"iterations; best shortcut, unseen mean: {best:.2f}")
    for name, acc in cnn:
        value = _mean(acc["unseen"].values())
        if value is not None:
            lines.append(f"{name}: unseen mean {value:.2f}, {value - best:+.2f} over the best shortcut")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    torch.set_num_threads(1)  # many tiny fits: threads only add synchronisation
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("data", type=Path, help="the dataset root")
    ap.add_argument("--model", type=Path, help="the tactile model whose split is used (default DATA/models/tactile)")
    ap.add_argument("--cnn", type=Path, help="`clothcli eval --json` output to print beside the baselines")
    ap.add_argument("--json", type=Path, help="write the audit as JSON")
    ap.add_argument("--markdown", type=Path, help="write the table as Markdown")
    args = ap.parse_args(argv)
    try:
        model = resolve_model_path(args.model or args.data / "models" / "tactile")
        audit = run_audit(args.data, model)
        cnn = cnn_columns(args.cnn)
    except Exception as exc:  # noqa: BLE001 - a benchmark script: one line, not a traceback
        print(f"audit_shortcuts: {exc}", file=sys.stderr)
        return 1
    text = to_markdown(audit, cnn)
    print(text, end="")
    if args.markdown:
        args.markdown.write_text(text)
    if args.json:
        args.json.write_text(json.dumps({"counts": audit.counts, "majority": audit.majority,
                                         "accuracy": audit.accuracy, "cnn": dict(cnn)}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
