"""Learning benchmarks: DataLoader throughput from the HDF5 store vs the same frames from memory,
training steps/s of the compact networks, and inference latency per recording on CPU.

    .venv/bin/python bench/bench_learn.py                 # a synthetic store (24 valid of 32 iterations, 320x240)
    .venv/bin/python bench/bench_learn.py --data DIR      # an existing store (e.g. the simulated benchmark)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
from rich.console import Console
from rich.table import Table
from torch.utils.data import DataLoader, Dataset

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from clothcli.learn.datasets import (  # noqa: E402
    ContactIndex,
    TactileDataset,
    collect_samples,
    read_frames,
    worker_init,
)
from clothcli.learn.infer import LoadedModel, predict_iteration  # noqa: E402
from clothcli.learn.metrics import masked_loss  # noqa: E402
from clothcli.learn.models import arch_spec, build_model  # noqa: E402
from clothcli.learn.preprocess import tactile_input, tactile_sequence  # noqa: E402
from clothcli.perception.frames import sequence_indices  # noqa: E402
from clothcli.schema import load_schema  # noqa: E402
from clothcli.store.catalog import Catalog  # noqa: E402
from clothcli.store.recording import open_iteration  # noqa: E402


class InMemory(Dataset):
    """The same inputs as TactileDataset (eval mode), from frames already in memory."""

    def __init__(self, ds: TactileDataset):
        self.ds, self.items = ds, []
        for i, s in enumerate(ds.samples):
            with open_iteration(ds.files.root / s.path) as h5:
                index, n = ds.max_contact[i]
                idx = sequence_indices(index, n) if ds.mode == "video" else np.array([max(index, 0)])
                self.items.append((read_frames(h5, idx), h5["gelsight/background"][()], s.targets))

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int):
        frames, bg, targets = self.items[i]
        x = (tactile_sequence(frames, bg, self.ds.input_hw) if self.ds.mode == "video"
             else tactile_input(frames[0], bg, self.ds.input_hw))
        return torch.from_numpy(x), torch.tensor(targets)


def frames_per_s(ds: Dataset, frames_per_item: int, workers: int, repeats: int = 2) -> float:
    best = 0.0
    for _ in range(repeats):
        loader = DataLoader(ds, batch_size=16, num_workers=workers, worker_init_fn=worker_init)
        t0 = time.perf_counter()
        n = sum(len(x) for x, _ in loader)
        best = max(best, n * frames_per_item / (time.perf_counter() - t0))
    return best


def steps_per_s(network: str, batch: int, keys: dict[str, int], steps: int = 8) -> float:
    h, w = arch_spec("compact").input_hw
    model = build_model(network, "compact", keys).train()
    opt = torch.optim.SGD(model.parameters(), lr=0.01, momentum=0.9)
    x = torch.randn(batch, 9, 3, h, w) if network == "video" else torch.randn(batch, 3, h, w)
    t = torch.stack([torch.randint(0, n, (batch,)) for n in keys.values()], 1)
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        loss, _, _ = masked_loss(model(x), t, list(keys))
        opt.zero_grad()
        loss.backward()
        opt.step()
        times.append(time.perf_counter() - t0)
    return 1.0 / float(np.median(times[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, help="an existing store (default: a synthetic one)")
    parser.add_argument("--items", type=int, default=24, help="iterations to load")
    args = parser.parse_args()
    console = Console()
    schema = load_schema()
    heads = {p.key: p.n_classes for p in schema.properties}
    with tempfile.TemporaryDirectory() as tmp:
        root = args.data
        if root is None:
            from learn_store import make_learn_store

            root = make_learn_store(Path(tmp) / "data", n_garments=4, iterations=8, n_frames=15, height=240,
                                    width=320)
        with Catalog.open(root, create=False) as catalog:
            samples = collect_samples(catalog, schema, "tactile")[: args.items]
        contact = ContactIndex(Path(tmp) / "contact_index.json")
        t0 = time.perf_counter()
        contact.ensure(root, [s.path for s in samples], workers=2)
        scan_s = time.perf_counter() - t0
        hw = arch_spec("compact").input_hw
        table = Table("measure", "value", title=f"learning on CPU ({len(samples)} recordings, {torch.get_num_threads()}"
                      " torch threads)")
        table.add_row("max-contact scan (whole videos, 2 workers)", f"{len(samples) / scan_s:.1f} recordings/s")
        for mode, per_item in (("image", 1), ("video", 9)):
            store_ds = TactileDataset(root, samples, contact, mode, hw)
            memory_ds = InMemory(store_ds)
            for workers in (0, 2):
                from_store = frames_per_s(store_ds, per_item, workers)
                from_memory = frames_per_s(memory_ds, per_item, workers)
                table.add_row(f"{mode} DataLoader, {workers} workers: HDF5 / memory (ratio)",
                              f"{from_store:.0f} / {from_memory:.0f} frames/s ({from_store / from_memory:.2f})")
        for network in ("tactile", "video"):
            rate = steps_per_s(network, 32, heads)
            per = 32 * (9 if network == "video" else 1)
            table.add_row(f"train compact {network}, batch 32", f"{rate:.2f} steps/s ({rate * per:.0f} frames/s)")
        for network in ("tactile", "video"):
            model = build_model(network, "compact", heads).eval()
            loaded = LoadedModel(model, network, "compact", hw, list(heads), schema, "bench")
            times = []
            for s in samples[:12]:
                t0 = time.perf_counter()
                predict_iteration(loaded, root / s.path)
                times.append(time.perf_counter() - t0)
            table.add_row(f"infer compact {network}, per recording (read + contact + forward)",
                          f"{1000 * float(np.median(times)):.0f} ms")
        console.print(table)


if __name__ == "__main__":
    main()
