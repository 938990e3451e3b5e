"""Training throughput at the network's input size: images/s of the loader alone (the decoded cache), of the
model alone (synthetic batches already on the device), and of both together (the training step clothcli
runs: bf16 autocast and channels-last on CUDA, pinned memory, non-blocking copies).

    .venv/bin/python bench/bench_train.py --device cpu --arch compact               # CI size, CPU
    .venv/bin/python bench/bench_train.py --device cuda --arch vgg19 --items 2048 --batch 64 --workers 8
    .venv/bin/python bench/bench_train.py --startup 6616    # a 6616-iteration store: cache build, then the
                                                            # time from `train` to its first training step
    .venv/bin/python bench/bench_train.py --side-by-side /tmp/base --data SMALL   # `train tactile --epochs 5`
        # with default threads and workers, this checkout and another (e.g. `git worktree add /tmp/base
        # 64d1c6a`), alternating, on a store both read (format 1: made by the older one's `sim dataset
        # --preset small`)

On CPU the VGG figures are small (a VGG19 step at 224x224 takes seconds per image there); the figure to
report for the paper's VGG19 is the CUDA one, on a GPU machine.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import torch
from rich.console import Console
from rich.table import Table

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from clothcli.learn import ddp  # noqa: E402
from clothcli.learn.datasets import collect_samples, make_dataset, make_loader, prepare_samples  # noqa: E402
from clothcli.learn.models import arch_spec, build_model  # noqa: E402
from clothcli.learn.train import TrainConfig, _Step, train  # noqa: E402
from clothcli.schema import load_schema  # noqa: E402
from clothcli.store.catalog import Catalog  # noqa: E402


def _rate(fn, images_per_call: int, calls: int, sync) -> float:
    fn()  # warm-up (cuDNN autotuning, allocator)
    sync()
    t0 = time.perf_counter()
    for _ in range(calls):
        fn()
    sync()
    return images_per_call * calls / (time.perf_counter() - t0)


def throughput(args, console: Console) -> None:
    from learn_store import make_learn_store

    device = ddp.resolve_device(args.device, ddp.DistEnv())
    cuda = device.type == "cuda"
    sync = torch.cuda.synchronize if cuda else (lambda: None)
    schema = load_schema()
    heads = {p.key: p.n_classes for p in schema.properties}
    hw = arch_spec(args.arch).input_hw
    with tempfile.TemporaryDirectory() as tmp:
        root = make_learn_store(Path(tmp) / "data", n_garments=max(2, args.items // 8), iterations=8, n_frames=12,
                                height=240, width=320)
        with Catalog.open(root, create=False) as catalog:
            samples = collect_samples(catalog, schema, "tactile")
        prepared = prepare_samples(root, "tactile", samples, hw, True, workers=args.workers)
        dataset = make_dataset("tactile", root, samples, prepared.cache, hw, True, 0)

        def batches():
            return make_loader(dataset, args.batch, args.workers, shuffle=True, drop_last=True, pin_memory=cuda)

        model = build_model("tactile", args.arch, heads)
        model.to(device, memory_format=torch.channels_last) if cuda else model.to(device)
        optimizer = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9)
        step = _Step(model, optimizer, list(heads), device, 10.0, cuda if args.amp is None else args.amp, cuda)
        model.train()
        steps = max(1, len(samples) // args.batch)

        def loader_alone():
            for x, _ in batches():
                x.to(device, non_blocking=True)

        x0 = torch.randn(args.batch, 3, *hw).to(device)
        t0 = torch.zeros(args.batch, len(heads), dtype=torch.long).to(device)
        best = {"loader alone (cache)": 0.0, "model alone (batches on the device)": 0.0,
                "loader and model (the training step)": 0.0}
        for _ in range(args.rounds):  # alternating, best of each: other load hits all three alike
            for name, fn, images in (
                ("loader alone (cache)", loader_alone, steps * args.batch),
                ("model alone (batches on the device)", lambda: [step(x0, t0) for _ in range(steps)],
                 steps * args.batch),
                ("loader and model (the training step)", lambda: [step(x, t) for x, t in batches()],
                 steps * args.batch),
            ):
                best[name] = max(best[name], _rate(fn, images, 1, sync))
        rows = list(best.items())
    table = Table("measure", "images/s", title=f"{args.arch} tactile training at {hw[0]}x{hw[1]} on {device} "
                  f"(batch {args.batch}, {args.workers} workers, amp {step.amp}, {torch.get_num_threads()} threads)")
    for name, value in rows:
        table.add_row(name, f"{value:.0f}")
    console.print(table)


def startup(args, console: Console) -> None:
    """A store of `args.startup` iterations (small frames): build the cache, then time train's start-up."""
    from learn_store import make_learn_store

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        root = make_learn_store(Path(tmp) / "data", n_garments=-(-args.startup // 8), iterations=8, n_frames=6,
                                height=24, width=32)  # 6616 = 827 garments x 8 iterations
        console.print(f"store: {time.perf_counter() - t0:.0f} s")
        config = TrainConfig("tactile", epochs=1, batch=32, device="cpu", workers=2)
        t0 = time.perf_counter()
        first = train(root, Path(tmp) / "m1", config)
        build_s = time.perf_counter() - t0
        second = train(root, Path(tmp) / "m2", TrainConfig("tactile", epochs=1, batch=32, device="cpu", workers=2))
    with Catalog.open(root, create=False) as catalog:
        total = len(catalog.iterations())
    table = Table("measure", "value", title=f"train tactile on a {total}-iteration store "
                  f"({sum(first.counts.values())} valid and labelled)")
    table.add_row("first train: cache built, then first epoch", f"{first.startup_s:.1f} s to the first step "
                  f"({first.cached} recordings cached, {first.scanned} scanned; whole run {build_s:.0f} s)")
    table.add_row("next train on the same store: from the call to the first training step",
                  f"{second.startup_s:.1f} s ({second.cached} recordings cached, {second.scanned} scanned)")
    console.print(table)


def side_by_side(args, console: Console) -> None:
    """Wall time of `clothcli train tactile --epochs 5` (defaults otherwise) from two checkouts, alternating."""
    import os
    import subprocess

    code = "import sys; from clothcli.cli.app import main; sys.argv[0] = 'clothcli'; main()"
    times: dict[str, list[float]] = {"this checkout": [], str(args.side_by_side): []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for name, src in (("this checkout", None), (str(args.side_by_side), args.side_by_side)):
                env = dict(os.environ)
                if src is not None:
                    env["PYTHONPATH"] = str(src)
                env.pop("OMP_NUM_THREADS", None)
                out = Path(tmp) / f"{len(times[name])}-{r}-{abs(hash(name))}"
                t0 = time.perf_counter()
                # cwd outside any checkout: `python -c` puts the working folder first on sys.path
                subprocess.run([sys.executable, "-c", code, "--data", str(Path(args.data).resolve()), "train",
                                "tactile", "--epochs", "5", "--out", str(out), "--device", "cpu"], env=env, check=True,
                               stdout=subprocess.DEVNULL, cwd=tmp)
                times[name].append(time.perf_counter() - t0)
    table = Table("code", "wall s per run", "best", title=f"train tactile --epochs 5 on {args.data} (default threads "
                  f"and workers; load average {os.getloadavg()[0]:.1f})")
    for name, values in times.items():
        table.add_row(name, " / ".join(f"{v:.1f}" for v in values), f"{min(values):.1f}")
    console.print(table)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--arch", default="compact")
    parser.add_argument("--items", type=int, default=64, help="recordings in the synthetic store")
    parser.add_argument("--batch", type=int, default=16)
    parser.add_argument("--workers", type=int, default=0)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument("--amp", action=argparse.BooleanOptionalAction, default=None)
    parser.add_argument("--startup", type=int, default=0, help="measure train's start-up on a store this large")
    parser.add_argument("--side-by-side", type=Path, help="another checkout to time `train` against")
    parser.add_argument("--data", type=Path, help="--side-by-side: the store to train on")
    args = parser.parse_args()
    console = Console()
    if args.side_by_side:
        side_by_side(args, console)
    elif args.startup:
        startup(args, console)
    else:
        throughput(args, console)


if __name__ == "__main__":
    main()
