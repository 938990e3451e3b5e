"""The paper's Table II for this data: per-property accuracy on seen (validation) and unseen (test)
garments beside chance, with confusion matrices; for the depth network (Sec. V-B) its grip-success
accuracy against chance and the success rate of the grips it would choose against a random choice.

Seen/unseen come from the split saved in the model, applied to the catalog as it is now.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from clothcli.learn import ddp
from clothcli.learn.calibration import calibrate, expected_calibration_error, temperatures_of
from clothcli.learn.checkpoint import check_schema, load_checkpoint, model_from_checkpoint, resolve_model_path
from clothcli.learn.datasets import collect_samples, make_dataset, make_loader, prepare_samples
from clothcli.learn.metrics import HeadScore, mean_accuracy, predict, score_all
from clothcli.learn.options import GRIP_HEAD, learning_kinds
from clothcli.learn.preprocess import markers_of
from clothcli.learn.provenance import check_model_dataset
from clothcli.learn.splits import Split
from clothcli.learn.train import labelled, partition
from clothcli.schema import Schema
from clothcli.store.catalog import Catalog

SETS = {"seen": "val", "unseen": "test"}
INPUT_NAME = {"tactile": "image", "video": "video", "depth": "depth"}


@dataclass
class GripScore:
    """Depth network on one set: accuracy, and success rates of choosing grips by its score."""

    n: int
    accuracy: float | None
    chance: float  # 0.5: a binary guess
    random_choice: float | None  # success rate of a grip chosen at random (the set's base rate)
    network_choice: float | None  # success rate among the grips the network predicts to succeed
    top_quarter: float | None  # success rate of the quarter of grips the network scores highest


@dataclass
class ModelEval:
    path: str
    network: str
    arch: str
    input: str  # 'image', 'video', 'depth': the column name in Table II
    trained_s: float
    epochs: int
    counts: dict[str, int]
    chance: dict[str, float]
    names: dict[str, str]
    scores: dict[str, list[HeadScore]]  # 'seen' / 'unseen' → one score per head
    grip: dict[str, GripScore] = field(default_factory=dict)
    temperatures: dict[str, float] = field(default_factory=dict)  # the model's calibration, applied to the scores
    ece: dict[str, dict[str, float | None]] = field(default_factory=dict)  # set → head → expected calibration error
    unreadable: list[tuple[str, str]] = field(default_factory=list)  # recordings skipped (path, why)
    kinds: list[str] = field(default_factory=list)  # session kinds measured on (collect, import[, explore])
    dataset_note: str = ""  # set where the model is measured on another dataset than its own (--data)

    @property
    def measured(self) -> bool:
        return bool(self.counts.get("val") or self.counts.get("test"))

    def accuracy(self, set_name: str, key: str) -> float | None:
        return next((s.accuracy for s in self.scores[set_name] if s.key == key), None)

    def to_dict(self) -> dict[str, Any]:
        doc = asdict(self)
        for set_name in self.scores:
            doc[f"mean_accuracy_{set_name}"] = mean_accuracy(self.scores[set_name])
            values = [v for v in self.ece.get(set_name, {}).values() if v is not None]
            doc[f"mean_ece_{set_name}"] = float(np.mean(values)) if values else None
        return doc


def grip_score(probs: np.ndarray, targets: np.ndarray) -> GripScore:
    if len(targets) == 0:
        return GripScore(0, None, 0.5, None, None, None)
    success = targets.astype(bool)
    p = probs[:, 1]
    chosen = p >= 0.5
    top = np.argsort(-p, kind="stable")[: max(1, len(p) // 4)]
    return GripScore(
        n=int(len(targets)), accuracy=float((chosen == success).mean()), chance=0.5,
        random_choice=float(success.mean()),
        network_choice=float(success[chosen].mean()) if chosen.any() else None,
        top_quarter=float(success[top].mean()),
    )


def evaluate_model(model_path: str | Path, root: Path, schema: Schema, workers: int = 0, device: str = "cpu",
                   batch: int = 32, progress=None, use_cache: bool = True, strict: bool = False,
                   include: tuple[str, ...] = (), explicit_data: bool = True) -> ModelEval:
    """Table II of one model on the store at `root`, on its split's seen and unseen garments. A store other
    than the model's own is refused unless `explicit_data` (the user named it) and its garments are there.
    Unreadable recordings are skipped and listed in `unreadable` (`strict`: refused). Torch's threads are the
    caller's to set (`learn.threads`)."""
    path = resolve_model_path(model_path)
    doc = load_checkpoint(path)
    check_schema(doc, schema, path)
    kinds = learning_kinds(include)
    with Catalog.open(root, create=False, readonly=None) as catalog:
        note = check_model_dataset(doc, catalog, explicit_data, model_path) or ""
        samples = labelled(collect_samples(catalog, schema, doc["network"], kinds))
    model = model_from_checkpoint(doc)
    torch_device = ddp.resolve_device(device, ddp.DistEnv())
    model.to(torch_device)
    network, keys, sizes = doc["network"], list(doc["head_keys"]), list(doc["head_sizes"])
    if GRIP_HEAD in keys:  # Table II scores the properties (grip quality: bench/grip_confidence.py)
        sizes.pop(keys.index(GRIP_HEAD))
        keys.remove(GRIP_HEAD)
    parts = partition(samples, Split.from_dict(doc["split"]))
    input_hw = tuple(doc["input_hw"])
    prepared = prepare_samples(root, network, parts["val"] + parts["test"], input_hw, use_cache, max(workers, 1),
                               progress, strict, markers_of(doc))
    readable = {s.path for s in prepared.samples}
    parts = {role: [s for s in part if role == "train" or s.path in readable] for role, part in parts.items()}
    if network == "depth":
        chance, names = {keys[0]: 0.5}, {keys[0]: "Grip success"}
    else:
        chance = {p.key: p.chance for p in schema.properties}
        names = {p.key: p.name for p in schema.properties}
    result = ModelEval(str(path), network, doc["arch"], INPUT_NAME[network], float(doc["trained_s"]),
                       int(doc["epoch"]) + 1, {k: len(v) for k, v in parts.items()}, chance, names, {},
                       temperatures=temperatures_of(doc), unreadable=prepared.unreadable, kinds=list(kinds),
                       dataset_note=note)
    for set_name, role in SETS.items():
        dataset = make_dataset(network, root, parts[role], prepared.cache, input_hw, False, 0)
        loader = make_loader(dataset, batch, workers if not use_cache else 0, pin_memory=torch_device.type == "cuda")
        probs, targets = predict(model, loader, torch_device, keys)
        probs = calibrate(probs, result.temperatures)
        result.scores[set_name] = score_all(probs, targets, keys, sizes)
        result.ece[set_name] = {k: expected_calibration_error(probs[k], targets[:, j]) if len(targets) else None
                                for j, k in enumerate(keys)}
        if network == "depth":
            result.grip[set_name] = grip_score(probs[keys[0]], targets[:, 0] if len(targets) else targets)
    return result


# ---- rendering: Table II as rows, JSON, Markdown, PNG -------------------------------------------------

def _fmt(value: float | None) -> str:
    return "–" if value is None else f"{value:.2f}"


def table_rows(evals: list[ModelEval]) -> tuple[list[str], list[list[str]]]:
    """Table II's layout: property, chance, then seen columns and unseen columns, one per model."""
    tactile = [e for e in evals if e.network != "depth"]
    header = ["Property", "Chance"]
    header += [f"Seen {e.input}" for e in tactile] + [f"Unseen {e.input}" for e in tactile]
    rows: list[list[str]] = []
    if tactile:
        for key, name in tactile[0].names.items():
            row = [name, _fmt(tactile[0].chance[key])]
            row += [_fmt(e.accuracy("seen", key)) for e in tactile]
            row += [_fmt(e.accuracy("unseen", key)) for e in tactile]
            rows.append(row)
        rows.append(["Mean", _fmt(float(np.mean(list(tactile[0].chance.values()))))]
                    + [_fmt(mean_accuracy(e.scores["seen"])) for e in tactile]
                    + [_fmt(mean_accuracy(e.scores["unseen"])) for e in tactile])
        rows.append(["Calibration error (ECE, mean)", "–"] + [_fmt(mean_ece(e, "seen")) for e in tactile]
                    + [_fmt(mean_ece(e, "unseen")) for e in tactile])
    return header, rows


def mean_ece(e: ModelEval, set_name: str) -> float | None:
    values = [v for v in e.ece.get(set_name, {}).values() if v is not None]
    return float(np.mean(values)) if values else None


def grip_rows(evals: list[ModelEval]) -> tuple[list[str], list[list[str]]]:
    header = ["Depth model", "Set", "n", "Accuracy", "Chance", "Random choice", "Network choice", "Top quarter"]
    rows = []
    for e in evals:
        for set_name, g in e.grip.items():
            rows.append([Path(e.path).parent.name or e.path, set_name, str(g.n), _fmt(g.accuracy), _fmt(g.chance),
                         _fmt(g.random_choice), _fmt(g.network_choice), _fmt(g.top_quarter)])
    return header, rows


def to_markdown(evals: list[ModelEval]) -> str:
    out: list[str] = []
    for header, rows in (table_rows(evals), grip_rows(evals)):
        if not rows:
            continue
        out.append("| " + " | ".join(header) + " |")
        out.append("|" + "|".join("---" for _ in header) + "|")
        out += ["| " + " | ".join(r) + " |" for r in rows]
        out.append("")
    counts = "; ".join(f"{e.input} ({e.arch}): {e.counts['train']} train / {e.counts['val']} seen / "
                       f"{e.counts['test']} unseen iterations, {e.epochs} epochs, trained {e.trained_s:.0f} s"
                       for e in evals)
    out.append(counts)
    return "\n".join(out) + "\n"


def to_json(evals: list[ModelEval]) -> str:
    return json.dumps([e.to_dict() for e in evals], indent=1)


def to_png(evals: list[ModelEval], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tactile = [e for e in evals if e.network != "depth"]
    if tactile:
        keys = list(tactile[0].names)
        bars = [("chance", [tactile[0].chance[k] for k in keys])]
        for set_name in SETS:
            bars += [(f"{set_name} {e.input}", [e.accuracy(set_name, k) or 0.0 for k in keys]) for e in tactile]
        labels = [tactile[0].names[k] for k in keys]
    else:
        labels = ["accuracy", "chance", "random choice", "network choice"]
        bars = [(set_name, [g.accuracy or 0.0, g.chance, g.random_choice or 0.0, g.network_choice or 0.0])
                for e in evals for set_name, g in e.grip.items()]
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(labels) + 2), 4), dpi=110)
    width = 0.8 / max(len(bars), 1)
    x = np.arange(len(labels))
    for i, (name, values) in enumerate(bars):
        ax.bar(x + (i - (len(bars) - 1) / 2) * width, values, width, label=name)
    ax.set_xticks(x, labels, rotation=30, ha="right")
    ax.set_ylim(0, 1)
    ax.set_ylabel("accuracy")
    ax.legend(fontsize=8)
    ax.set_title("Property perception on seen and unseen garments" if tactile else "Grip success")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
