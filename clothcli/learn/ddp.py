"""Data-parallel training through `torchrun` (DistributedDataParallel).

`torchrun` sets RANK / WORLD_SIZE / LOCAL_RANK / MASTER_ADDR / MASTER_PORT; `clothcli train` sees them
and joins the group: NCCL on CUDA (one GPU per local rank), gloo on CPU. Each rank trains on its shard
of the training set (DistributedSampler), gradients are averaged by DDP, and only rank 0 scans the
store, validates, writes checkpoints and the metrics log and shows progress. Without those variables
training is a plain single process.

    torchrun --nproc_per_node 2 .venv/bin/clothcli --data DATA train tactile --out runs/t1 --device cpu
    torchrun --nnodes 2 --node_rank R --master_addr HOST --nproc_per_node 8 \
        .venv/bin/clothcli --data DATA train tactile --arch vgg19 --device cuda --out runs/t1
"""

from __future__ import annotations

import gc
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

from clothcli.errors import ClothError


@dataclass(frozen=True)
class DistEnv:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def env_from_torchrun() -> DistEnv:
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return DistEnv(int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0")))


def resolve_device(name: str, env: DistEnv) -> torch.device:
    """'cpu', 'cuda', 'cuda:N' or 'auto'; under torchrun each rank takes the GPU of its local rank."""
    text = (name or "auto").strip().lower()
    if text == "auto":
        text = "cuda" if torch.cuda.is_available() else "cpu"
    if text.startswith("cuda"):
        if not torch.cuda.is_available():
            raise ClothError(f"--device {name}: no CUDA device is available here (use --device cpu)")
        if text == "cuda":
            text = f"cuda:{env.local_rank if env.enabled else 0}"
    try:
        device = torch.device(text)
    except RuntimeError:
        raise ClothError(f"--device {name!r} is not a device (cpu, cuda, cuda:N, auto)") from None
    if device.type not in ("cpu", "cuda"):
        raise ClothError(f"--device {name!r}: only cpu and cuda are supported")
    return device


def init(env: DistEnv, device: torch.device) -> None:
    if env.enabled and not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")


def shutdown(env: DistEnv) -> None:
    """Leave the group. The collection first is for a race in torch/gloo at exit, not for memory: a gloo
    worker thread that drops the last reference to a Python-made tensor of the last collective needs the
    GIL, and if the interpreter is already finalizing, Python ends that thread (pthread_exit) inside C++
    that may not unwind: "terminate called without an active exception", SIGABRT, after the model was
    saved. The group's C++ threads outlive `destroy_process_group`, so this cannot be joined away; the
    collection's pause lets them finish first. Measured with two gloo ranks doing a DDP step and an
    all_gather_object: 10 aborts in 210 runs without it, 0 in 140 with it."""
    if env.enabled and dist.is_initialized():
        gc.collect()
        dist.destroy_process_group()


def barrier(env: DistEnv) -> None:
    if env.enabled:
        dist.barrier()


def wrap(model: nn.Module, env: DistEnv, device: torch.device) -> nn.Module:
    if not env.enabled:
        return model
    ids = [device.index] if device.type == "cuda" else None
    return nn.parallel.DistributedDataParallel(model, device_ids=ids)


def all_reduce_sum(values: torch.Tensor, env: DistEnv) -> torch.Tensor:
    """Sum a CPU float tensor over the ranks (running loss and accuracy counts)."""
    if env.enabled:
        backend_device = values.device
        if dist.get_backend() == "nccl":
            values = values.cuda()
        dist.all_reduce(values, op=dist.ReduceOp.SUM)
        values = values.to(backend_device)
    return values

