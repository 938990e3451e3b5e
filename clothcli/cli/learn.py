"""`clothcli train`, `clothcli eval`, `clothcli infer`: the paper's tactile and depth networks."""

from __future__ import annotations

import json
from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from clothcli.cli.common import Command, check_seed, console, data_root, err_console, state
from clothcli.errors import ClothError
from clothcli.learn.options import (
    ARCH_NAMES,
    COMBINE_METHODS,
    DEFAULT_ARCH,
    DEFAULT_MARKERS,
    GRIP_CLASSES,
    INCLUDE_KINDS,
    MARKER_MODES,
    PAPER_ARCH,
    SPLIT_MODES,
)
from clothcli.schema import load_schema

INCLUDE_HELP = (f"Also use iterations of these session kinds ({' | '.join(INCLUDE_KINDS)}; repeatable). Default: "
                "collect and import sessions only, not the robot's own explore trials.")


def register(app: typer.Typer) -> None:
    @app.command("train", cls=Command)
    def train_cmd(
        ctx: typer.Context,
        network: str = typer.Argument(..., help="tactile (one image) | video (9 frames + LSTM) | depth (grip)"),
        arch: str = typer.Option(DEFAULT_ARCH, "--arch",
                                 help=f"{' | '.join(ARCH_NAMES)}; the paper: " +
                                 ", ".join(f"{k} {v}" for k, v in PAPER_ARCH.items())),
        epochs: int = typer.Option(30, "--epochs", help="Total epochs (with --resume: up to this many)."),
        batch: int = typer.Option(32, "--batch", help="Batch size (per process under torchrun)."),
        lr: float = typer.Option(0.01, "--lr", help="SGD learning rate (momentum 0.9)."),
        device: str = typer.Option("auto", "--device", help="cpu | cuda | cuda:N | auto"),
        out: Path | None = typer.Option(None, "--out", help="Output folder (default DATA/models/NETWORK)."),
        resume: bool = typer.Option(False, "--resume", help="Continue the checkpoint in --out."),
        pretrained: Path | None = typer.Option(None, "--pretrained", dir_okay=False,
                                               help="Weights to start from: a torchvision VGG state dict "
                                               "(ImageNet) or another clothcli model."),
        seed: int = typer.Option(0, "--seed", help="Seed of the split, the shuffling and the augmentation."),
        workers: int = typer.Option(None, "--workers", help="DataLoader worker processes (default: 0 reading "
                                    "the cache on CPU, else 2; the cache is built on 2 or this many)."),
        threads: int = typer.Option(None, "--threads", help="Torch threads (default: $OMP_NUM_THREADS, else "
                                    "cores - workers, at least 1)."),
        cache: bool = typer.Option(True, "--cache/--no-cache", help="Read epochs from the decoded cache "
                                   "(DATA/cache) or straight from the recordings."),
        strict: bool = typer.Option(False, "--strict", help="Stop on an unreadable recording instead of skipping it."),
        amp: bool = typer.Option(None, "--amp/--no-amp", help="bf16 autocast (default: on for CUDA, off for CPU)."),
        split: str = typer.Option("random", "--split", help=f"{' | '.join(SPLIT_MODES)} (icra18: the imported "
                                  "dataset's own train/test garments)"),
        split_file: Path | None = typer.Option(None, "--split-file", dir_okay=False,
                                               help="Fix the split from a split.json (e.g. another model's)."),
        include: list[str] = typer.Option(None, "--include", metavar="explore",
                                          help=INCLUDE_HELP),
        grip_head: bool = typer.Option(True, "--grip-head/--no-grip-head",
                                       help="Tactile networks: also learn P(good data) from the reviews (valid "
                                       "against poor grips: contact, reviewed invalid); the confidence of a "
                                       "trial uses it. --no-grip-head: the paper's heads only."),
        markers: str = typer.Option(DEFAULT_MARKERS, "--markers", help=f"{' | '.join(MARKER_MODES)}: tactile "
                                    "networks: remove the GelSight's printed marker dots from each frame and its "
                                    "background before the difference (they hide the cloth's texture), or keep "
                                    "the frames as recorded (the paper; the dots' motion shows the gel's shear)."),
    ) -> None:
        """Train a network on the store; `torchrun --nproc_per_node N .venv/bin/clothcli train ...` runs DDP."""
        from clothcli.learn.ddp import env_from_torchrun
        from clothcli.learn.train import TrainConfig, train

        check_seed(seed)
        config = TrainConfig(network=network, arch=arch, epochs=epochs, batch=batch, lr=lr, seed=seed,
                             workers=workers, device=device, split=split,
                             split_file=str(split_file) if split_file else None,
                             pretrained=str(pretrained) if pretrained else None, threads=threads, cache=cache,
                             strict=strict, amp=amp, include=list(include or []), grip_head=grip_head,
                             markers=markers)
        root = data_root(ctx)
        out_dir = out or (root / "models" / network)
        result = train(root, out_dir, config, resume=resume, console=console)
        if not env_from_torchrun().is_main:
            return
        table = Table(title=f"{arch} {network} model")
        for col in ("epochs", "train / seen / unseen iterations", "skipped unreadable", "last train loss",
                    "seen accuracy (mean)", "trained s"):
            table.add_column(col)
        last = result.history[-1] if result.history else {}
        table.add_row(str(last.get("epoch", "–")), " / ".join(str(result.counts.get(k, 0)) for k in
                                                              ("train", "val", "test")),
                      str(len(result.unreadable)), str(last.get("train_loss", "–")), str(last.get("val_acc", "–")),
                      f"{result.trained_s:.1f}")
        table.caption = (f"{result.threads} torch thread(s); cache: {result.cached} recording(s) added, "
                         f"{result.scanned} without a stored contact measure judged now")
        console.print(table)
        console.print(f"model: {result.checkpoint}  (metrics: {result.checkpoint.parent / 'metrics.csv'})")

    @app.command("eval", cls=Command)
    def eval_cmd(
        ctx: typer.Context,
        models: list[Path] = typer.Argument(..., help="Model files or training folders (e.g. image and video)."),
        json_file: Path | None = typer.Option(None, "--json", dir_okay=False, help="Write the results as JSON."),
        markdown: Path | None = typer.Option(None, "--markdown", dir_okay=False, help="Write Table II as Markdown."),
        png: Path | None = typer.Option(None, "--png", dir_okay=False, help="Write a bar chart (PNG)."),
        confusion: bool = typer.Option(False, "--confusion", help="Print the confusion matrices (unseen)."),
        workers: int = typer.Option(2, "--workers", help="Processes that build the cache (or read recordings "
                                    "with --no-cache)."),
        device: str = typer.Option("auto", "--device", help="cpu | cuda | cuda:N | auto"),
        threads: int = typer.Option(None, "--threads", help="Torch threads (default: $OMP_NUM_THREADS, else "
                                    "cores - workers, at least 1)."),
        cache: bool = typer.Option(True, "--cache/--no-cache", help="Use the decoded cache (DATA/cache)."),
        strict: bool = typer.Option(False, "--strict", help="Stop on an unreadable recording instead of skipping it."),
        include: list[str] = typer.Option(None, "--include", metavar="explore", help=INCLUDE_HELP),
    ) -> None:
        """Per-property accuracy on seen and unseen garments beside chance (the paper's Table II).

        Measured on the store the model was trained on; another store only with --data and its garments there.
        """
        from rich.progress import Progress

        from clothcli.learn.evaluate import evaluate_model, grip_rows, table_rows, to_json, to_markdown, to_png
        from clothcli.learn.threads import thread_count, torch_threads
        from clothcli.learn.train import report_unreadable

        schema = load_schema()
        explicit = state(ctx).data_explicit
        evals = []
        with torch_threads(thread_count(0 if cache else workers, threads)), \
                Progress(console=console, transient=True) as bar:
            for m in models:
                e = evaluate_model(m, data_root(ctx), schema, workers, device, progress=bar, use_cache=cache,
                                   strict=strict, include=tuple(include or ()), explicit_data=explicit)
                if not e.measured:
                    raise ClothError(f"{m}: nothing to measure in {data_root(ctx)}: no iteration of its seen or "
                                     f"unseen garments ({e.counts['train']} train / 0 seen / 0 unseen)")
                if e.dataset_note:
                    err_console.print(f"[yellow]warning:[/] {escape(e.dataset_note)}", highlight=False,
                                      soft_wrap=True)
                evals.append(e)
        for e in evals:
            report_unreadable(console, e.unreadable)
        for header, rows in (table_rows(evals), grip_rows(evals)):
            if rows:
                table = Table(*header, title="Property perception (Table II)" if header[0] == "Property" else
                              "Grip-point selection")
                for r in rows:
                    table.add_row(*r)
                console.print(table)
        for e in evals:
            skipped = f", {len(e.unreadable)} unreadable skipped" if e.unreadable else ""
            console.print(f"{e.input} ({e.arch}, {e.epochs} epochs, trained {e.trained_s:.0f} s): "
                          f"{e.counts['train']} train / {e.counts['val']} seen / {e.counts['test']} unseen{skipped}")
        if confusion:
            for e in evals:
                for s in e.scores["unseen"]:
                    console.print(_confusion_table(e, s, schema))
        for path, text in ((json_file, to_json), (markdown, to_markdown)):
            if path is not None:
                path.write_text(text(evals))
        if png is not None:
            to_png(evals, png)

    @app.command("infer", cls=Command)
    def infer_cmd(
        ctx: typer.Context,
        recordings: list[Path] = typer.Argument(..., help="Iteration files (.h5), session folders, GelSight "
                                                "videos (.mp4/.avi)."),
        model: Path = typer.Option(None, "--model", help="A model file or a training folder (default: the "
                                   "dataset's tactile model, where DATA/models holds exactly one)."),
        as_json: bool = typer.Option(False, "--json", help="Print JSON instead of tables."),
        background: Path | None = typer.Option(None, "--background", dir_okay=False,
                                               help="The sensor's no-contact image for a video file "
                                               "(default: the video's first frame)."),
        method: str = typer.Option("product", "--combine", help="Session: normalised product | mean."),
        threads: int = typer.Option(None, "--threads", help="Torch threads (default: $OMP_NUM_THREADS, else "
                                    "all cores)."),
    ) -> None:
        """Every property's predicted class and probability, and the re-trial verdict (washing method ≥ 0.75)."""
        from clothcli.learn.infer import infer_path, load_model
        from clothcli.learn.threads import thread_count, torch_threads

        if method not in COMBINE_METHODS:
            raise ClothError(f"--combine {method!r}: choose one of {', '.join(COMBINE_METHODS)}")
        root = data_root(ctx)
        loaded = load_model(model if model is not None else default_tactile_model(root), load_schema())
        with torch_threads(thread_count(0, threads)):
            results = [infer_path(loaded, _locate(p, root), background, method) for p in recordings]
        if as_json:
            typer.echo(json.dumps([{"source": r.source, "kind": r.kind,
                                    "predictions": [p.to_dict() for p in r.predictions],
                                    "combined": r.combined.to_dict() if r.combined else None}
                                   for r in results], indent=1))
            return
        for r in results:
            for p in r.predictions:
                console.print(_prediction_table(p))
            if r.combined is not None:
                console.print(_prediction_table(r.combined, f"combined ({method}, {r.combined.combined_from} "
                                                "iterations)"))


def default_tactile_model(root: Path) -> Path:
    """The one tactile (image or video) model under DATA/models; none or several: one line saying so."""
    from clothcli.learn.checkpoint import CHECKPOINT_FILE, model_network

    models_dir = root / "models"
    found = sorted(p for p in models_dir.glob(f"*/{CHECKPOINT_FILE}") if model_network(p) in ("tactile", "video"))
    if len(found) == 1:
        return found[0]
    if not found:
        raise ClothError(f"no tactile model in {models_dir}; train one (`clothcli train tactile`) or pass --model")
    names = ", ".join(str(p.parent) for p in found)
    raise ClothError(f"{len(found)} tactile models in {models_dir} ({names}); choose one with --model")


def _locate(path: Path, root: Path) -> Path:
    """As given, or relative to the dataset root (the catalog stores paths that way)."""
    return path if path.exists() or not (root / path).exists() else root / path


def _prediction_table(pred, title: str | None = None) -> Table:
    table = Table("Property", "Predicted", "Probability", title=title or pred.source)
    for p in pred.properties:
        table.add_row(p.name, p.class_name, f"{p.probability:.2f}")
    notes = []
    if pred.contact is not None:
        notes.append(f"contact: {'yes' if pred.contact else 'NO'} (max-contact frame {pred.max_contact_index})")
    if pred.grip_quality is not None:
        notes.append(f"P(good data) {pred.grip_quality:.2f}")
    if pred.gel_deposit:
        notes.append(f"gel check: {pred.gel_deposit:.0%} of the gel darker than usual (a deposit? clean the gel)")
    if pred.confident is not None:
        notes.append("confident" if pred.confident else "not confident: re-try (washing method < 0.75)")
    table.caption = "; ".join(notes)
    return table


def _confusion_table(e, score, schema) -> Table:
    classes = list(GRIP_CLASSES) if e.network == "depth" else schema.get(score.key).class_keys()
    table = Table("true \\ predicted", *classes, title=f"{e.input}: {e.names[score.key]} (unseen)")
    for name, row in zip(classes, score.confusion, strict=True):
        table.add_row(name, *[str(v) for v in row])
    return table
