"""Training (Sec. IV-C): SGD, dropout 0.5, one loss per property, the paper's split and augmentation.

Every epoch ends with a validation pass (seen garments), a row in `metrics.csv` and an atomically
written `model.pt` carrying the config, the schema hash, the split, the metrics history, the optimizer
and RNG states: `--resume` continues from the last finished epoch after an interruption.
"""

from __future__ import annotations

import csv
import io
import random
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from torch.utils.data import DataLoader, DistributedSampler

from clothcli.errors import ClothError, ModelError
from clothcli.learn import ddp
from clothcli.learn.checkpoint import (
    CHECKPOINT_FILE,
    check_pretrained_split,
    load_checkpoint,
    save_checkpoint,
    split_provenance,
)
from clothcli.learn.datasets import (
    CONTACT_INDEX_FILE,
    MISSING,
    ContactIndex,
    Sample,
    collect_samples,
    garment_strata,
    head_sizes,
    make_dataset,
    worker_init,
)
from clothcli.learn.metrics import masked_loss, mean_accuracy, predict, score_all
from clothcli.learn.models import NETWORKS, arch_spec, build_model, load_pretrained_file
from clothcli.learn.options import learning_kinds
from clothcli.learn.splits import SPLIT_MODES, Split, check_split_garments, load_split_file, make_split
from clothcli.schema import Schema, load_schema
from clothcli.store import durable
from clothcli.store.catalog import Catalog, folder_writable, utc_now

METRICS_FILE = "metrics.csv"
SPLIT_FILE = "split.json"


@dataclass
class TrainConfig:
    network: str
    arch: str = "compact"
    epochs: int = 30
    batch: int = 32
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 5e-4
    dropout: float = 0.5
    grad_clip: float = 10.0  # max gradient norm: eleven summed losses make early steps spiky
    seed: int = 0
    workers: int = 2
    device: str = "auto"
    split: str = "random"
    split_file: str | None = None
    pretrained: str | None = None
    include: list[str] = field(default_factory=list)  # session kinds beyond collect/import (`--include explore`)

    def check(self) -> None:
        learning_kinds(self.include)
        if self.network not in NETWORKS:
            raise ClothError(f"unknown network {self.network!r}; choose one of {', '.join(NETWORKS)}")
        arch_spec(self.arch)
        if self.split not in SPLIT_MODES:
            raise ClothError(f"--split {self.split!r}: choose one of {', '.join(SPLIT_MODES)}")
        for name in ("epochs", "batch"):
            if getattr(self, name) < 1:
                raise ClothError(f"--{name} must be at least 1")
        if self.workers < 0:
            raise ClothError("--workers must be 0 or more")
        if not self.lr > 0:
            raise ClothError("--lr must be positive")


@dataclass
class TrainResult:
    checkpoint: Path
    history: list[dict[str, Any]] = field(default_factory=list)
    trained_s: float = 0.0
    counts: dict[str, int] = field(default_factory=dict)


def split_for(catalog: Catalog, schema: Schema, config: TrainConfig) -> Split:
    if config.split_file:
        split = load_split_file(config.split_file)
        check_split_garments(split, [g["garment_id"] for g in catalog.garments()],
                             f"--split-file {config.split_file}")
        return split
    rows = catalog.iterations(kinds=learning_kinds(config.include))
    splits = {int(g["garment_id"]): g.get("split") for g in catalog.garments()}
    return make_split(garment_strata(catalog, schema), [(r.garment_id, r.path, r.effective_valid) for r in rows],
                      config.seed, config.split, splits)


def partition(samples: list[Sample], split: Split) -> dict[str, list[Sample]]:
    parts: dict[str, list[Sample]] = {"train": [], "val": [], "test": []}
    for s in samples:
        role = split.role(s.garment_id, s.path)
        if role is not None:
            parts[role].append(s)
    return parts


def labelled(samples: list[Sample]) -> list[Sample]:
    return [s for s in samples if any(t != MISSING for t in s.targets)]


def _seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def _progress(console: Console | None, enabled: bool, running_metrics: bool = True) -> Progress:
    extra = [TextColumn("loss {task.fields[loss]:.3f}  acc {task.fields[acc]:.3f}")] if running_metrics else []
    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), *extra,
        TimeElapsedColumn(), TimeRemainingColumn(), console=console, disable=not enabled, transient=False,
    )


def _write_metrics(path: Path, history: list[dict[str, Any]]) -> None:
    """The whole history, rewritten atomically: after a resume the log holds each epoch exactly once."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(history[-1]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(history)
    durable.write_text(path, buf.getvalue())


def _loader(dataset, batch: int, workers: int, shuffle: bool, seed: int, epoch: int, env: ddp.DistEnv,
            drop_last: bool = False) -> DataLoader:
    sampler = None
    generator = None
    if env.enabled and shuffle:
        sampler = DistributedSampler(dataset, num_replicas=env.world_size, rank=env.rank, shuffle=True,
                                     seed=seed, drop_last=drop_last)
        sampler.set_epoch(epoch)
    elif shuffle:
        generator = torch.Generator().manual_seed(seed * 100_003 + epoch)
    return DataLoader(dataset, batch_size=batch, shuffle=shuffle and sampler is None, sampler=sampler,
                      generator=generator, num_workers=workers, worker_init_fn=worker_init,
                      drop_last=drop_last)


def train(root: Path, out_dir: Path, config: TrainConfig, resume: bool = False, console: Console | None = None,
          schema: Schema | None = None) -> TrainResult:
    """Train `config.network` on the store at `root`; write the model and its log into `out_dir`."""
    config.check()
    if not folder_writable(out_dir):
        raise ClothError(f"cannot write the model to {out_dir}: the folder is read-only; pass --out DIR")
    env = ddp.env_from_torchrun()
    device = ddp.resolve_device(config.device, env)
    out_dir = Path(out_dir)
    ckpt_path = out_dir / CHECKPOINT_FILE
    schema = schema or load_schema()
    previous = _previous(ckpt_path, config, resume, schema)
    ddp.init(env, device)
    try:
        return _train(root, out_dir, ckpt_path, config, previous, env, device, schema, console)
    finally:
        ddp.shutdown(env)


def _previous(ckpt_path: Path, config: TrainConfig, resume: bool, schema: Schema) -> dict[str, Any] | None:
    if not resume:
        if ckpt_path.exists():
            raise ModelError(f"{ckpt_path} exists; pass --resume to continue it or choose another --out")
        return None
    if not ckpt_path.exists():
        raise ModelError(f"--resume: no checkpoint at {ckpt_path}")
    doc = load_checkpoint(ckpt_path)
    if (doc["network"], doc["arch"]) != (config.network, config.arch):
        raise ModelError(f"--resume: {ckpt_path} is a {doc['arch']} {doc['network']} model, "
                         f"not {config.arch} {config.network}")
    if doc["network"] != "depth" and doc["schema"]["schema_hash"] != schema.content_hash:
        raise ModelError(f"--resume: {ckpt_path} was trained under another label schema")
    return doc


def _train(root: Path, out_dir: Path, ckpt_path: Path, config: TrainConfig, previous: dict[str, Any] | None,
           env: ddp.DistEnv, device: torch.device, schema: Schema, console: Console | None) -> TrainResult:
    _seed_everything(config.seed + env.rank)
    with Catalog.open(root, create=False, readonly=None) as catalog:
        samples = labelled(collect_samples(catalog, schema, config.network, learning_kinds(config.include)))
        split = Split.from_dict(previous["split"]) if previous else split_for(catalog, schema, config)
        dataset_id = catalog.catalog_id
    if not samples:
        what = "iterations" if config.network == "depth" else "effectively valid iterations of labelled garments"
        raise ClothError(f"no {what} in {root}; collect and label data first")
    parts = partition(samples, split)
    if not parts["train"]:
        raise ClothError("the split leaves no training iterations; collect more data or check --split-file")
    if config.pretrained and not previous:
        check_pretrained_split(config.pretrained, split)
    spec = arch_spec(config.arch)
    heads = head_sizes(config.network, schema)
    keys, sizes = list(heads), list(heads.values())

    contact = None
    if config.network != "depth":
        contact = ContactIndex(out_dir / CONTACT_INDEX_FILE)
        if env.is_main:
            with _progress(console, True, running_metrics=False) as bar:
                contact.ensure(root, [s.path for s in samples], config.workers, bar)
        ddp.barrier(env)
        contact = ContactIndex(out_dir / CONTACT_INDEX_FILE)
    train_set = make_dataset(config.network, root, parts["train"], contact, spec.input_hw, True, config.seed)
    val_set = make_dataset(config.network, root, parts["val"], contact, spec.input_hw, False, config.seed)

    model = build_model(config.network, config.arch, heads, config.dropout)
    if previous:
        model.load_state_dict(previous["model_state"])
    elif config.pretrained:
        loaded = load_pretrained_file(model, config.pretrained)
        if env.is_main and console:
            console.print(f"pretrained: {len(loaded)} tensors from {config.pretrained}")
    model.to(device)
    net = ddp.wrap(model, env, device)
    optimizer = torch.optim.SGD(model.parameters(), lr=config.lr, momentum=config.momentum,
                                weight_decay=config.weight_decay)
    history: list[dict[str, Any]] = list(previous["history"]) if previous else []
    trained_s = float(previous["trained_s"]) if previous else 0.0
    start_epoch = int(previous["epoch"]) + 1 if previous else 0
    if previous:
        optimizer.load_state_dict(previous["optimizer_state"])
        torch.set_rng_state(previous["torch_rng"])
    if env.is_main:
        out_dir.mkdir(parents=True, exist_ok=True)
        split.save(out_dir / SPLIT_FILE)
    counts = {k: len(v) for k, v in parts.items()}
    # a last batch of one sample would make BatchNorm's batch statistics meaningless
    drop_last = len(train_set) > config.batch * env.world_size
    steps_per_epoch = len(_loader(train_set, config.batch, 0, True, config.seed, 0, env, drop_last))
    remaining = max(config.epochs - start_epoch, 0)
    with _progress(console, env.is_main) as bar:
        task = bar.add_task("train", total=steps_per_epoch * remaining, loss=0.0, acc=0.0)
        for epoch in range(start_epoch, config.epochs):
            t0 = time.perf_counter()
            train_set.set_epoch(epoch)
            bar.update(task, description=f"{config.network} epoch {epoch + 1}/{config.epochs}")
            loader = _loader(train_set, config.batch, config.workers, True, config.seed, epoch, env, drop_last)
            loss, acc = _train_epoch(net, optimizer, loader, keys, device, env, bar, task, config.grad_clip)
            trained_s += time.perf_counter() - t0
            row = {"epoch": epoch + 1, "seconds": round(trained_s, 2), "lr": config.lr,
                   "train_loss": round(loss, 5), "train_acc": round(acc, 5)}
            if env.is_main:
                row.update(_validate(model, val_set, config, device, keys, sizes))
                history.append(row)
                save_checkpoint(ckpt_path, {**_payload(model, optimizer, config, schema, split, epoch, history,
                                                       trained_s, keys, sizes, spec.input_hw, counts, root),
                                            "dataset_id": dataset_id})
                _write_metrics(out_dir / METRICS_FILE, history)
            ddp.barrier(env)
    return TrainResult(ckpt_path, history, trained_s, counts)


def _train_epoch(net, optimizer, loader, keys, device, env, bar, task, grad_clip: float) -> tuple[float, float]:
    net.train()
    sums = torch.zeros(3)  # loss * batches, correct, counted
    batches = 0
    for x, t in loader:
        x, t = x.to(device, non_blocking=True), t.to(device, non_blocking=True)
        loss, correct, counted = masked_loss(net(x), t, keys)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), grad_clip)
        optimizer.step()
        if not torch.isfinite(loss):
            raise ClothError("training diverged (loss is not finite); lower --lr")
        batches += 1
        sums += torch.tensor([loss.item(), float(correct.sum()), float(counted.sum())])
        running = ddp.all_reduce_sum(sums.clone(), env) if env.enabled else sums
        n_batches = batches * env.world_size
        bar.update(task, advance=1, loss=float(running[0] / n_batches), acc=float(running[1] / max(running[2], 1)))
    total = ddp.all_reduce_sum(sums.clone(), env)
    return float(total[0] / max(batches * env.world_size, 1)), float(total[1] / max(total[2], 1))


def _validate(model, val_set, config: TrainConfig, device, keys, sizes) -> dict[str, Any]:
    if len(val_set) == 0:
        return {"val_loss": "", "val_acc": ""}
    loader = DataLoader(val_set, batch_size=config.batch, num_workers=config.workers, worker_init_fn=worker_init)
    probs, targets = predict(model, loader, device, keys)
    scores = score_all(probs, targets, keys, sizes)
    losses = [s.loss for s in scores if s.loss is not None]
    row: dict[str, Any] = {"val_loss": round(float(np.sum(losses)), 5) if losses else "",
                           "val_acc": round(mean_accuracy(scores) or 0.0, 5)}
    for s in scores:
        row[f"val_acc_{s.key}"] = "" if s.accuracy is None else round(s.accuracy, 5)
    return row


def _payload(model, optimizer, config: TrainConfig, schema: Schema, split: Split, epoch: int, history, trained_s,
             keys, sizes, input_hw, counts, root) -> dict[str, Any]:
    return {
        "network": config.network, "arch": config.arch, "input_hw": list(input_hw),
        "head_keys": keys, "head_sizes": sizes, "schema": schema.tag(), "config": asdict(config),
        "split": split.to_dict(), "epoch": epoch, "epochs_planned": config.epochs, "history": history,
        **split_provenance(split),
        "trained_s": trained_s, "counts": counts, "data_root": str(Path(root).resolve()), "saved_at": utc_now(),
        "model_state": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer_state": optimizer.state_dict(), "torch_rng": torch.get_rng_state(),
    }
