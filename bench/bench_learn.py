"""Learning data path benchmarks, per core (the main process, one torch thread, no loader workers):

1. the decoded cache's image loader at 64x80 (compact) and 224x224 (VGG) against the landed loader (format-1
   files, read as clothcli 64d1c6a read them: open, deflate-decode the frame and the 48-chunk background,
   resize both), measured in the same run;
2. the direct HDF5 loader (format 2, no cache) against the same inputs already decoded in memory;
3. the cache build, and how many recordings it had to scan for their max-contact frame (new-format
   recordings carry it: 0);
4. the loader feeding the compact network: training steps/s with the loader against the model alone;
5. inference per recording (read + contact + forward, compact network, one thread); with `--against SRC`
   also another checkout's inference on the same files (e.g. `git worktree add /tmp/base a8abce7`), in
   alternating subprocesses, side by side.

Rates are per CPU second of the benchmark's one-threaded process, so that other load on a shared
machine does not count; the cache build is wall time with 2 workers.

    .venv/bin/python bench/bench_learn.py [--size 640x480] [--items 24] [--frames 15] [--against SRC]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import time
from collections import OrderedDict
from pathlib import Path

import cv2
import numpy as np
import torch
from rich.console import Console
from rich.table import Table
from torch.utils.data import DataLoader, Dataset

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from clothcli.learn.datasets import collect_samples, make_dataset, make_loader, prepare_samples  # noqa: E402
from clothcli.learn.infer import LoadedModel, predict_iteration  # noqa: E402
from clothcli.learn.metrics import masked_loss  # noqa: E402
from clothcli.learn.models import arch_spec, build_model  # noqa: E402
from clothcli.learn.preprocess import tactile_input  # noqa: E402
from clothcli.schema import load_schema  # noqa: E402
from clothcli.store.catalog import Catalog  # noqa: E402
from clothcli.store.recording import open_iteration  # noqa: E402

BATCH = 32


class LandedLoader(Dataset):
    """The image loader of clothcli 64d1c6a (learn/datasets.py there), on the files it wrote (format 1): a
    few open files per process, the full-size background read once per open file, the max-contact frame
    read and both resized for every item. The max-contact frames are given (the landed scan is not timed)."""

    def __init__(self, root: Path, paths: list[str], max_contact: list[int], input_hw):
        self.root, self.paths, self.max_contact, self.input_hw = root, paths, max_contact, input_hw
        self.files: OrderedDict = OrderedDict()

    def __len__(self) -> int:
        return len(self.paths)

    def __getitem__(self, i: int):
        rel = self.paths[i]
        entry = self.files.pop(rel, None)
        if entry is None:
            entry = [open_iteration(self.root / rel), None]
            while len(self.files) >= 16:
                self.files.popitem(last=False)[1][0].close()
        self.files[rel] = entry
        if entry[1] is None:
            entry[1] = entry[0]["gelsight/background"][()]
        x = tactile_input(entry[0]["gelsight/frames"][self.max_contact[i]], entry[1], self.input_hw)
        return torch.from_numpy(x), torch.zeros(11, dtype=torch.long)


class InMemory(Dataset):
    """The same image inputs from frames already decoded in memory (full size): preprocessing only."""

    def __init__(self, root: Path, paths: list[str], max_contact: list[int], input_hw):
        self.items, self.input_hw = [], input_hw
        for rel, m in zip(paths, max_contact, strict=True):
            with open_iteration(root / rel) as h5:
                self.items.append((h5["gelsight/frames"][m], h5["gelsight/background"][()]))

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int):
        frame, bg = self.items[i]
        return torch.from_numpy(tactile_input(frame, bg, self.input_hw)), torch.zeros(11, dtype=torch.long)


def frames_per_s(loader: DataLoader, frames_per_item: int, repeats: int = 3) -> float:
    """Frames per CPU second of this one-threaded process (per core: on a shared machine the wall clock
    also counts the time other processes held the core), best of `repeats`."""
    best = 0.0
    for _ in range(repeats):
        t0 = time.process_time()
        n = sum(len(x) for x, _ in loader)
        best = max(best, n * frames_per_item / max(time.process_time() - t0, 1e-9))
    return best


def plain_loader(ds: Dataset) -> DataLoader:
    return DataLoader(ds, batch_size=BATCH, num_workers=0)


def steps_per_s(model, batches, keys: list[str], opt) -> float:
    """Steps per CPU second (one thread, loader in this process)."""
    n = 0
    t0 = time.process_time()
    for x, t in batches:
        loss, _, _ = masked_loss(model(x), t, keys)
        opt.zero_grad()
        loss.backward()
        opt.step()
        n += 1
    return n / max(time.process_time() - t0, 1e-9)


def model_bound(train_set, heads: dict[str, int], hw, rounds: int = 4) -> tuple[float, float]:
    """(steps/s fed by the cache loader, steps/s on batches already in memory), best of alternating rounds."""
    keys = list(heads)
    model = build_model("tactile", "compact", heads).train()
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9)
    steps = len(train_set) // BATCH
    fixed = [(torch.randn(BATCH, 3, *hw), torch.zeros(BATCH, len(keys), dtype=torch.long))] * steps
    fed = alone = 0.0
    for _ in range(rounds):
        alone = max(alone, steps_per_s(model, fixed, keys, opt))
        fed = max(fed, steps_per_s(model, make_loader(train_set, BATCH, 0, shuffle=True, drop_last=True), keys, opt))
    return fed, alone


INFER_SNIPPET = """
import sys, time, numpy as np, torch, cv2
from pathlib import Path
torch.set_num_threads(1); cv2.setNumThreads(1)
from clothcli.learn.infer import LoadedModel, predict_iteration
from clothcli.learn.models import arch_spec, build_model
from clothcli.schema import load_schema
schema = load_schema(); heads = {p.key: p.n_classes for p in schema.properties}
out = []
for network in ("tactile", "video"):
    m = LoadedModel(build_model(network, "compact", heads).eval(), network, "compact", arch_spec("compact").input_hw,
                    list(heads), schema, "bench")
    times = []
    for p in sys.argv[1:]:
        t0 = time.process_time(); predict_iteration(m, p); times.append(time.process_time() - t0)
    out.append(f"{1000 * float(np.median(times)):.1f}")
print(" ".join(out))
"""


def infer_side_by_side(files: list[Path], trees: list[Path], rounds: int = 3) -> dict[Path, list[str]]:
    """Median CPU ms per recording (tactile, video) of each checkout's inference, alternating subprocesses."""
    out: dict[Path, list[str]] = {t: [] for t in trees}
    for _ in range(rounds):
        for tree in trees:
            env = dict(os.environ, PYTHONPATH=str(tree))
            line = subprocess.run([sys.executable, "-c", INFER_SNIPPET, *map(str, files)], cwd=tree, env=env,
                                  capture_output=True, text=True, check=True).stdout.split()
            out[tree].append("/".join(line))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="320x240", help="GelSight frame size WxH of the synthetic store")
    parser.add_argument("--items", type=int, default=48, help="recordings (about 3/4 are valid)")
    parser.add_argument("--frames", type=int, default=15, help="frames per recording")
    parser.add_argument("--against", type=Path, help="another clothcli checkout whose inference runs beside this one")
    args = parser.parse_args()
    width, height = (int(v) for v in args.size.lower().split("x"))
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    console = Console()
    schema = load_schema()
    heads = {p.key: p.n_classes for p in schema.properties}
    keys = list(heads)
    from learn_store import make_learn_store

    garments = max(2, args.items // 8)
    table = Table("measure", "value", title=f"learning data path per core: {width}x{height} frames, "
                  f"{args.frames} per recording, 1 torch thread, loader in the main process")
    with tempfile.TemporaryDirectory() as tmp:
        kw = {"n_garments": garments, "iterations": 8, "n_frames": args.frames, "height": height, "width": width}
        t0 = time.perf_counter()
        new = make_learn_store(Path(tmp) / "new", **kw)
        old = make_learn_store(Path(tmp) / "old", store_contact=False, format_version=1, **kw)
        console.print(f"stores written in {time.perf_counter() - t0:.0f} s")
        with Catalog.open(new, create=False) as catalog:
            samples = collect_samples(catalog, schema, "tactile")
        paths = [s.path for s in samples]

        for hw in ((64, 80), (224, 224)):
            t0 = time.perf_counter()
            prepared = prepare_samples(new, "tactile", samples, hw, True, workers=2)
            build_s = time.perf_counter() - t0
            if hw == (64, 80):
                table.add_row("cache build, format-2 store, 2 workers (recordings scanned for max contact)",
                              f"{len(samples) / build_s:.0f} recordings/s ({prepared.scanned} scanned)")
                old_prep = prepare_samples(old, "tactile", samples, hw, True, workers=2)
                table.add_row("cache build, format-1 store (recordings scanned for max contact)",
                              f"{old_prep.scanned} of {len(samples)} scanned, once")
            mc = [prepared.cache.entries[p].max_contact for p in paths]
            cached = frames_per_s(make_loader(make_dataset("tactile", new, samples, prepared.cache, hw, False, 0),
                                              BATCH, 0), 1)
            landed = frames_per_s(plain_loader(LandedLoader(old, paths, mc, hw)), 1)
            table.add_row(f"image loader {hw[0]}x{hw[1]}: cache / landed HDF5 (ratio)",
                          f"{cached:.0f} / {landed:.0f} frames/s ({cached / landed:.0f}x)")
            if hw == (64, 80):
                index = prepare_samples(new, "tactile", samples, hw, False)

                def direct_loader(index=index, hw=hw):
                    return make_loader(make_dataset("tactile", new, samples, index.cache, hw, False, 0), BATCH, 0)

                memory = frames_per_s(plain_loader(InMemory(new, paths, mc, hw)), 1)
                cold = frames_per_s(direct_loader(), 1, repeats=1)  # every file opened: the first epoch
                warm = frames_per_s(direct_loader(), 1)  # later epochs: the files stay open (up to 128)
                table.add_row("image loader 64x80: direct HDF5 (format 2), first epoch / later epochs / in memory",
                              f"{cold:.0f} / {warm:.0f} / {memory:.0f} frames/s ({cold / memory:.2f} / "
                              f"{warm / memory:.2f})")
                video = prepare_samples(new, "video", samples, hw, True, workers=2)
                vid = frames_per_s(make_loader(make_dataset("video", new, samples, video.cache, hw, False, 0),
                                               BATCH, 0), 9)
                table.add_row("video loader 64x80 (9 frames per item): cache", f"{vid:.0f} frames/s")

                train_set = make_dataset("tactile", new, samples, prepared.cache, hw, True, 0)
                fed, alone = model_bound(train_set, heads, hw)
                table.add_row("train compact tactile, batch 32: with the cache loader / model alone",
                              f"{fed:.1f} / {alone:.1f} steps/s ({fed / alone:.2f}: the model bounds it)")

        for network in ("tactile", "video"):
            model = build_model(network, "compact", heads).eval()
            kept = LoadedModel(model, network, "compact", arch_spec("compact").input_hw, keys, schema, "bench")
            removed = dataclasses.replace(kept, markers="remove")
            for label, root, loaded in (("format 2, stored contact", new, kept),
                                        ("format 1, contact computed", old, kept),
                                        ("format 2, markers removed (the default of new models)", new, removed)):
                times = []
                for rel in paths[:16]:
                    t0 = time.process_time()
                    predict_iteration(loaded, root / rel)
                    times.append(time.process_time() - t0)
                table.add_row(f"infer compact {network} per recording, {label} (read + contact + forward)",
                              f"{1000 * float(np.median(times)):.1f} ms CPU")
        if args.against:
            here = Path(__file__).resolve().parent.parent
            runs = infer_side_by_side([new / rel for rel in paths[:16]], [here, args.against.resolve()])
            for tree, label in ((here, "this checkout"), (args.against.resolve(), str(args.against))):
                table.add_row(f"infer compact tactile/video, format 2, {label} (3 alternating runs)",
                              ", ".join(runs[tree]) + " ms CPU")
    console.print(table)


if __name__ == "__main__":
    main()
