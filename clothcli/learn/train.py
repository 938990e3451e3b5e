"""Training (Sec. IV-C): SGD, dropout 0.5, one loss per property, the paper's split and augmentation.

Every epoch ends with a validation pass (seen garments), a row in `metrics.csv` and an atomically
written `model.pt` carrying the config, the schema hash, the split, the metrics history, the optimizer
and RNG states: `--resume` continues from the last finished epoch after an interruption.

Before the first epoch the decoded cache is built or reused (`learn/cache.py`) and unreadable
recordings are set aside with a warning (`strict`: refused). Torch's threads are sized beside the loader
workers (`learn/threads.py`). On CUDA: bf16 autocast, channels-last, pinned memory, non-blocking copies.
On CPU the run is deterministic for a seed (fixed threads, deterministic algorithms, seeded workers).
"""

from __future__ import annotations

import contextlib
import csv
import io
import random
import time
from collections.abc import Iterator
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
from clothcli.learn.cache import contact_measure_of
from clothcli.learn.calibration import fit_temperatures
from clothcli.learn.checkpoint import (
    CHECKPOINT_FILE,
    check_pretrained_split,
    load_checkpoint,
    save_checkpoint,
    split_provenance,
)
from clothcli.learn.datasets import (
    MISSING,
    Prepared,
    Sample,
    collect_samples,
    garment_strata,
    head_sizes,
    make_dataset,
    make_loader,
    prepare_samples,
)
from clothcli.learn.gel_check import deposit_share, reference_backgrounds
from clothcli.learn.grip_judge import JUDGE_MARKERS, MIN_PER_CLASS, fit_judge, judge_features
from clothcli.learn.metrics import masked_loss, mean_accuracy, predict, score_all
from clothcli.learn.models import GRIP_HEAD, NETWORKS, arch_spec, build_model, load_pretrained_file
from clothcli.learn.options import DEFAULT_MARKERS, check_markers, learning_kinds
from clothcli.learn.preprocess import markers_of
from clothcli.learn.splits import SPLIT_MODES, Split, check_split_garments, load_split_file, make_split
from clothcli.learn.threads import thread_count, torch_threads
from clothcli.schema import Schema, load_schema
from clothcli.store import durable
from clothcli.store.catalog import Catalog, folder_writable, utc_now
from clothcli.store.recording import attr_text, open_iteration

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
    workers: int | None = None  # None: 0 with the cache on CPU (a core reads ~10k cached images/s), else 2
    device: str = "auto"
    split: str = "random"
    split_file: str | None = None
    pretrained: str | None = None
    threads: int | None = None  # torch intra-op threads; None: the policy of learn/threads.py (stored resolved)
    cache: bool = True  # read epochs from the decoded cache (False: straight from the recordings)
    strict: bool = False  # refuse to train when a recording is unreadable (default: skip it, with a warning)
    amp: bool | None = None  # bf16 autocast; None: on for CUDA, off for CPU
    include: list[str] = field(default_factory=list)  # session kinds beyond collect/import (`--include explore`)
    # tactile networks: a grip-quality head learnt from the reviews (valid against poor grips), which makes the
    # trial's confidence (explore/decision.py) mean "good data and the right class"; False: the paper's heads
    grip_head: bool = True
    # tactile networks: remove the GelSight's printed marker dots before the difference (perception/markers.py),
    # or keep the frames as recorded (the paper's input)
    markers: str = DEFAULT_MARKERS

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
        if self.workers is not None and self.workers < 0:
            raise ClothError("--workers must be 0 or more")
        if self.threads is not None and self.threads < 1:
            raise ClothError("--threads must be at least 1")
        if not self.lr > 0:
            raise ClothError("--lr must be positive")
        check_markers(self.markers)


@dataclass
class TrainResult:
    checkpoint: Path
    history: list[dict[str, Any]] = field(default_factory=list)
    trained_s: float = 0.0
    counts: dict[str, int] = field(default_factory=dict)
    unreadable: list[tuple[str, str]] = field(default_factory=list)  # skipped recordings (path, why)
    scanned: int = 0  # recordings whose contact measure had to be computed (none stored, or an old verdict)
    cached: int = 0  # recordings newly added to the decoded cache
    startup_s: float = 0.0  # from the call to the first training step's loader, cache build included
    threads: int = 0


def split_for(catalog: Catalog, schema: Schema, config: TrainConfig) -> Split:
    if config.split_file:
        split = load_split_file(config.split_file)
        check_split_garments(split, [g["garment_id"] for g in catalog.garments()],
                             f"--split-file {config.split_file}")
        return split
    rows = sorted(catalog.iterations(kinds=learning_kinds(config.include)), key=lambda r: r.path)  # not row order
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
            drop_last: bool = False, pin_memory: bool = False) -> DataLoader:
    sampler = None
    generator = None
    if env.enabled and shuffle:
        sampler = DistributedSampler(dataset, num_replicas=env.world_size, rank=env.rank, shuffle=True,
                                     seed=seed, drop_last=drop_last)
        sampler.set_epoch(epoch)
    elif shuffle:
        generator = torch.Generator().manual_seed(seed * 100_003 + epoch)
    return make_loader(dataset, batch, workers, shuffle, generator, sampler, drop_last, pin_memory)


def resolve_workers(workers: int | None, use_cache: bool, device: torch.device) -> int:
    if workers is not None:
        return workers
    return 0 if use_cache and device.type == "cpu" else 2


@contextlib.contextmanager
def run_settings(config: TrainConfig, device: torch.device, workers: int) -> Iterator[int]:
    """Fixed threads and, on CPU, deterministic algorithms for the run; restored afterwards."""
    threads = thread_count(workers, config.threads)
    deterministic = torch.are_deterministic_algorithms_enabled()
    benchmark = torch.backends.cudnn.benchmark
    with torch_threads(threads):
        if device.type == "cpu":
            torch.use_deterministic_algorithms(True)
        else:  # CUDA: cuDNN picks the fastest kernels (not bit-repeatable; see the README)
            torch.backends.cudnn.benchmark = True
        try:
            yield threads
        finally:
            torch.use_deterministic_algorithms(deterministic)
            torch.backends.cudnn.benchmark = benchmark


def train(root: Path, out_dir: Path, config: TrainConfig, resume: bool = False, console: Console | None = None,
          schema: Schema | None = None) -> TrainResult:
    """Train `config.network` on the store at `root`; write the model and its log into `out_dir`."""
    started = time.perf_counter()
    config.check()
    if not folder_writable(out_dir):
        raise ClothError(f"cannot write the model to {out_dir}: the folder is read-only; pass --out DIR")
    env = ddp.env_from_torchrun()
    device = ddp.resolve_device(config.device, env)
    out_dir = Path(out_dir)
    ckpt_path = out_dir / CHECKPOINT_FILE
    schema = schema or load_schema()
    previous = _previous(ckpt_path, config, resume, schema)
    if previous and config.threads is None:  # a resumed run keeps the thread count it started with
        config.threads = previous["config"].get("threads")
    workers = resolve_workers(config.workers, config.cache, device)
    ddp.init(env, device)
    try:
        with run_settings(config, device, workers) as threads:
            config.threads = threads
            return _train(root, out_dir, ckpt_path, config, previous, env, device, schema, console, workers,
                          started)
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
    if doc["network"] != "depth" and markers_of(doc) != config.markers:
        raise ModelError(f"--resume: {ckpt_path} was trained with --markers {markers_of(doc)}; pass the same")
    return doc


def _prepare(root: Path, config: TrainConfig, samples: list[Sample], input_hw, env: ddp.DistEnv, workers: int,
             console: Console | None) -> Prepared:
    """Rank 0 builds the cache (and finds unreadable recordings); the other ranks then read what it built."""
    build_workers = _build_workers(config, workers)
    prepared = None
    if env.is_main:
        with _progress(console, True, running_metrics=False) as bar:
            prepared = prepare_samples(root, config.network, samples, input_hw, config.cache, build_workers, bar,
                                       config.strict, config.markers)
        report_unreadable(console, prepared.unreadable)
    ddp.barrier(env)
    if prepared is None:
        prepared = prepare_samples(root, config.network, samples, input_hw, config.cache, 0, None, config.strict,
                                   config.markers)
    return prepared


def report_unreadable(console: Console | None, unreadable: list[tuple[str, str]], limit: int = 20) -> None:
    """One warning naming each unreadable recording that was skipped (the first `limit` of them)."""
    if not unreadable or console is None:
        return
    console.print(f"[yellow]warning:[/] skipping {len(unreadable)} unreadable recording(s) (--strict stops "
                  "instead; `clothcli data check` tells more):", highlight=False)
    for path, why in unreadable[:limit]:
        console.print(f"  {path}: {why}", highlight=False, markup=False)
    if len(unreadable) > limit:
        console.print(f"  ... and {len(unreadable) - limit} more", highlight=False)


def _train(root: Path, out_dir: Path, ckpt_path: Path, config: TrainConfig, previous: dict[str, Any] | None,
           env: ddp.DistEnv, device: torch.device, schema: Schema, console: Console | None, workers: int,
           started: float) -> TrainResult:
    _seed_everything(config.seed + env.rank)
    with Catalog.open(root, create=False, readonly=None) as catalog:
        grip = config.network != "depth" and config.grip_head
        samples = labelled(collect_samples(catalog, schema, config.network, learning_kinds(config.include), grip))
        split = Split.from_dict(previous["split"]) if previous else split_for(catalog, schema, config)
        dataset_id = catalog.catalog_id
    n_props = len(schema.properties)
    if not samples or (grip and not any(t != MISSING for s in samples for t in s.targets[:n_props])):
        what = "iterations" if config.network == "depth" else "effectively valid iterations of labelled garments"
        raise ClothError(f"no {what} in {root}; collect and label data first")
    spec = arch_spec(config.arch)
    prepared = _prepare(root, config, samples, spec.input_hw, env, workers, console)
    parts = partition(prepared.samples, split)
    if not parts["train"]:
        raise ClothError("the split leaves no training iterations; collect more data or check --split-file")
    if config.pretrained and not previous:
        check_pretrained_split(config.pretrained, split)
    heads = head_sizes(config.network, schema, grip)
    keys, sizes = list(heads), list(heads.values())
    cache = prepared.cache
    train_set = make_dataset(config.network, root, parts["train"], cache, spec.input_hw, True, config.seed)
    val_set = make_dataset(config.network, root, parts["val"], cache, spec.input_hw, False, config.seed)
    cuda = device.type == "cuda"
    amp = cuda if config.amp is None else bool(config.amp)

    model = build_model(config.network, config.arch, heads, config.dropout)
    if previous:
        model.load_state_dict(previous["model_state"])
    elif config.pretrained:
        loaded = load_pretrained_file(model, config.pretrained)
        if env.is_main and console:
            console.print(f"pretrained: {len(loaded)} tensors from {config.pretrained}")
    model.to(device, memory_format=torch.channels_last) if cuda else model.to(device)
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
    fit_judge_here = grip and not previous and env.is_main  # (only rank 0 saves the model)
    judge = previous.get("grip_judge") if previous else (
        _fit_grip_judge(config.network, root, parts["train"], cache, spec.input_hw, _build_workers(config, workers))
        if fit_judge_here else None)
    if fit_judge_here and console:
        console.print(f"grip judge: fitted on {judge['n_good']} good and {judge['n_poor']} poor grips" if judge else
                      f"grip judge: fewer than {MIN_PER_CLASS} reviewed poor (or good) grips, P(good) from the head")
    # a last batch of one sample would make BatchNorm's batch statistics meaningless
    drop_last = len(train_set) > config.batch * env.world_size
    steps_per_epoch = len(_loader(train_set, config.batch, 0, True, config.seed, 0, env, drop_last))
    remaining = max(config.epochs - start_epoch, 0)
    step = _Step(net, optimizer, keys, device, config.grad_clip, amp, cuda)
    startup_s = time.perf_counter() - started
    with _progress(console, env.is_main) as bar:
        task = bar.add_task("train", total=steps_per_epoch * remaining, loss=0.0, acc=0.0)
        for epoch in range(start_epoch, config.epochs):
            t0 = time.perf_counter()
            train_set.set_epoch(epoch)
            bar.update(task, description=f"{config.network} epoch {epoch + 1}/{config.epochs}")
            loader = _loader(train_set, config.batch, workers, True, config.seed, epoch, env, drop_last, cuda)
            loss, acc = _train_epoch(step, loader, env, bar, task)
            trained_s += time.perf_counter() - t0
            row = {"epoch": epoch + 1, "seconds": round(trained_s, 2), "lr": config.lr,
                   "train_loss": round(loss, 5), "train_acc": round(acc, 5)}
            if env.is_main:
                scores, temperatures = _validate(model, val_set, config, device, keys, sizes, workers, step)
                row.update(scores)
                history.append(row)
                payload = _payload(model, optimizer, config, schema, split, epoch, history, trained_s, keys, sizes,
                                   spec.input_hw, counts, root)
                payload["calibration"] = {"method": "temperature", "fitted_on": "validation",
                                          "n": len(val_set), "temperatures": temperatures}
                payload["dataset_id"] = dataset_id
                payload["grip_judge"] = judge
                save_checkpoint(ckpt_path, payload)
                _write_metrics(out_dir / METRICS_FILE, history)
            ddp.barrier(env)
    return TrainResult(ckpt_path, history, trained_s, counts, prepared.unreadable, prepared.scanned,
                       prepared.added, startup_s, config.threads or 0)


def _build_workers(config: TrainConfig, workers: int) -> int:
    """The cache build reads with processes of its own: at least 2 unless the user asked for none."""
    return workers if config.workers is not None else 2


def _fit_grip_judge(network: str, root: Path, samples: list[Sample], cache, input_hw, build_workers: int = 0
                    ) -> dict[str, Any] | None:
    """The grip judge (learn/grip_judge.py) on the training split's max-contact frames at the network's input size
    with the markers kept (`JUDGE_MARKERS`: their drag shows a fold creeping or sliding, whatever the network
    reads), without augmentation, their contact measure and the gel check against each sensor's reference
    background (made from these iterations, stored with the judge): the reviewed valid iterations against the
    poor grips (the grip-quality head's targets)."""
    if not samples:
        return None
    if cache.spec.markers != JUDGE_MARKERS:  # the frames as recorded, from a cache of their own
        network = "tactile"
        numpy_state = np.random.get_state()
        with torch.random.fork_rng(devices=[]):  # its loader's workers draw seeds: the training's draws stay
            cache = prepare_samples(root, network, samples, input_hw, cache.spec.arrays, build_workers,
                                    markers=JUDGE_MARKERS).cache
        np.random.set_state(numpy_state)
    inputs = make_dataset(network, root, samples, cache, input_hw, False, 0)
    measures, backgrounds = [], []
    for sample in samples:
        with open_iteration(root / sample.path) as h5:
            measures.append(contact_measure_of(h5))
            backgrounds.append((attr_text(h5["gelsight"].attrs["sensor_id"]), h5["gelsight/background"][()]))
    references = reference_backgrounds(backgrounds, input_hw)
    features = []
    for i, ((scores, index), (sensor_id, background)) in enumerate(zip(measures, backgrounds, strict=True)):
        x = inputs[i][0].numpy()
        deposit = deposit_share(background, references.get(sensor_id))
        features.append(judge_features(x[-1] if x.ndim == 4 else x, scores, index, deposit))  # video: its last frame
    judge = fit_judge(np.array(features), np.array([s.targets[-1] == 1 for s in samples]))
    if judge is not None:
        judge["gel_references"] = {sensor: torch.from_numpy(ref) for sensor, ref in references.items()}
        judge["markers"] = JUDGE_MARKERS
    return judge


@dataclass
class _Step:
    """One optimisation step on a batch: device copies, autocast, loss, backward, clipped SGD step."""

    net: torch.nn.Module
    optimizer: torch.optim.Optimizer
    keys: list[str]
    device: torch.device
    grad_clip: float
    amp: bool
    channels_last: bool

    def inputs(self, x: torch.Tensor) -> torch.Tensor:
        x = x.to(self.device, non_blocking=True)
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last and x.ndim == 4 else x

    def autocast(self):
        return torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.amp)

    def __call__(self, x: torch.Tensor, t: torch.Tensor):
        x, t = self.inputs(x), t.to(self.device, non_blocking=True)
        with self.autocast():
            out = self.net(x)
        loss, correct, counted = masked_loss({k: v.float() for k, v in out.items()}, t, self.keys)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.net.parameters(), self.grad_clip)
        self.optimizer.step()
        return loss, correct, counted


def _train_epoch(step: _Step, loader, env, bar, task) -> tuple[float, float]:
    step.net.train()
    sums = torch.zeros(3)  # loss * batches, correct, counted
    batches = 0
    for x, t in loader:
        loss, correct, counted = step(x, t)
        if not torch.isfinite(loss):
            raise ClothError("training diverged (loss is not finite); lower --lr")
        batches += 1
        sums += torch.tensor([loss.item(), float(correct.sum()), float(counted.sum())])
        running = ddp.all_reduce_sum(sums.clone(), env) if env.enabled else sums
        n_batches = batches * env.world_size
        bar.update(task, advance=1, loss=float(running[0] / n_batches), acc=float(running[1] / max(running[2], 1)))
    total = ddp.all_reduce_sum(sums.clone(), env)
    return float(total[0] / max(batches * env.world_size, 1)), float(total[1] / max(total[2], 1))


def _validate(model, val_set, config: TrainConfig, device, keys, sizes, workers: int, step: _Step
              ) -> tuple[dict[str, Any], dict[str, float]]:
    """The epoch's validation row, and each head's temperature fitted on the same predictions."""
    if len(val_set) == 0:
        return {"val_loss": "", "val_acc": ""}, {k: 1.0 for k in keys}
    loader = make_loader(val_set, config.batch, workers, pin_memory=device.type == "cuda")
    with step.autocast():
        probs, targets = predict(model, loader, device, keys)
    temperatures = fit_temperatures(probs, targets, keys)
    scores = score_all(probs, targets, keys, sizes)
    losses = [s.loss for s in scores if s.loss is not None]
    row: dict[str, Any] = {"val_loss": round(float(np.sum(losses)), 5) if losses else "",
                           "val_acc": round(mean_accuracy([s for s in scores if s.key != GRIP_HEAD]) or 0.0, 5)}
    for s in scores:
        row[f"val_acc_{s.key}"] = "" if s.accuracy is None else round(s.accuracy, 5)
    return row, temperatures


def _payload(model, optimizer, config: TrainConfig, schema: Schema, split: Split, epoch: int, history, trained_s,
             keys, sizes, input_hw, counts, root) -> dict[str, Any]:
    return {
        "network": config.network, "arch": config.arch, "input_hw": list(input_hw), "markers": config.markers,
        "head_keys": keys, "head_sizes": sizes, "schema": schema.tag(), "config": asdict(config),
        "split": split.to_dict(), "epoch": epoch, "epochs_planned": config.epochs, "history": history,
        **split_provenance(split),
        "trained_s": trained_s, "counts": counts, "data_root": str(Path(root).resolve()), "saved_at": utc_now(),
        "model_state": {k: v.detach().cpu() for k, v in model.state_dict().items()},
        "optimizer_state": optimizer.state_dict(), "torch_rng": torch.get_rng_state(),
    }
