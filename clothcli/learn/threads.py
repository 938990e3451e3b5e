"""Torch's intra-op threads sized together with the loader's worker processes.

torch starts one thread per core by default; with DataLoader workers on the same cores the two fight
(measured on a loaded 2-core machine: a training step of 654 ms with the default threads against 86 ms
with one). The policy: `--threads N` when given; else `OMP_NUM_THREADS` when set; else the cores this
process may use, shared among the processes `torchrun` started on this machine, less the loader
workers, at least 1. The number is fixed for the whole run (and stored with a model), which also makes
CPU results repeatable run to run.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

from clothcli.errors import ClothError


def usable_cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def thread_count(workers: int = 0, threads: int | None = None) -> int:
    """How many intra-op threads torch should use beside `workers` loader processes."""
    if threads is not None:
        if int(threads) < 1:
            raise ClothError(f"--threads must be at least 1, got {threads}")
        return int(threads)
    env = os.environ.get("OMP_NUM_THREADS", "").strip()
    if env:
        try:
            value = int(env)
        except ValueError:
            raise ClothError(f"OMP_NUM_THREADS={env!r} is not a whole number") from None
        if value >= 1:
            return value
    local_ranks = max(1, int(os.environ.get("LOCAL_WORLD_SIZE", "1") or 1))
    return max(1, usable_cores() // local_ranks - max(0, int(workers)))


@contextmanager
def torch_threads(n: int) -> Iterator[int]:
    """Run with `n` intra-op threads, then restore the previous number (library callers share the process)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(n)
    try:
        yield n
    finally:
        torch.set_num_threads(before)
