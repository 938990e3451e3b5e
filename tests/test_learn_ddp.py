"""DDP as documented: `torchrun --nproc_per_node 2 clothcli train ...`, two CPU processes on gloo.

Real processes: torchrun starts both ranks, they rendezvous on loopback and average gradients. Beside the
end-to-end run, two ranks spawned here show the two properties DDP training rests on, with the product's
own loader and wrapper: each rank's shard of an epoch is disjoint from the other's and together they are
the training set, and after a backward pass every rank holds the mean of the ranks' gradients.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import torch
import torch.distributed as dist
import torch.multiprocessing as mp
from learn_store import make_learn_store
from torch.utils.data import TensorDataset

from clothcli.learn import ddp
from clothcli.learn.checkpoint import load_checkpoint
from clothcli.learn.train import _loader
from clothcli.store.catalog import Catalog

N_SAMPLES, WORLD = 10, 2


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_torchrun_two_cpu_processes_train_one_model(tmp_path):
    root = make_learn_store(tmp_path / "data", n_garments=5, iterations=4)
    out = tmp_path / "ddp"
    clothcli = shutil.which("clothcli", path=str(Path(sys.executable).parent))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "COLUMNS": "100"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "--master_addr", "127.0.0.1",
           "--master_port", str(_free_port()), clothcli, "--data", str(root), "train", "depth", "--epochs", "3",
           "--batch", "4", "--workers", "0", "--device", "cpu", "--out", str(out)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    doc = load_checkpoint(out)
    assert doc["epoch"] == 2 and len(doc["history"]) == 3
    pool, val = set(doc["split"]["pool_garments"]), set(doc["split"]["val_paths"])
    with Catalog.open(root) as catalog:  # the depth network trains on every pool iteration not held for val
        n_train = sum(1 for r in catalog.iterations() if r.garment_id in pool and r.path not in val)
    assert doc["counts"]["train"] == n_train > 0
    assert all(torch.isfinite(v).all() for v in doc["model_state"].values() if v.is_floating_point())
    assert proc.stdout.count("depth model") == 1  # only rank 0 reports


def _rank(rank: int, port: int, results: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(WORLD),
                      LOCAL_RANK=str(rank))
    env = ddp.env_from_torchrun()
    device = ddp.resolve_device("cpu", env)
    ddp.init(env, device)
    try:
        # shards: every index of two epochs, through the training loader (DistributedSampler, seeded, per epoch)
        data = TensorDataset(torch.arange(N_SAMPLES))
        shards = [[int(i) for (batch,) in _loader(data, 3, 0, True, 7, epoch, env) for i in batch]
                  for epoch in range(2)]
        # gradients: each rank its own batch; DDP's gradient against the plain per-rank gradients
        torch.manual_seed(0)
        model = torch.nn.Linear(3, 2)
        local = torch.nn.Linear(3, 2)
        local.load_state_dict(model.state_dict())
        x = torch.full((4, 3), float(rank + 1)) * torch.arange(1, 5).float()[:, None]
        net = ddp.wrap(model, env, device)
        (net(x) ** 2).sum().backward()
        (local(x) ** 2).sum().backward()
        gathered = [None] * WORLD
        dist.all_gather_object(gathered, {"shards": shards, "ddp": [p.grad.tolist() for p in model.parameters()],
                                          "local": [p.grad.tolist() for p in local.parameters()]})
        if rank == 0:
            torch.save(gathered, results)
    finally:
        ddp.shutdown(env)


def test_ddp_shards_are_disjoint_and_gradients_are_averaged(tmp_path):
    results = str(tmp_path / "ranks.pt")
    mp.spawn(_rank, args=(_free_port(), results), nprocs=WORLD, join=True)
    ranks = torch.load(results, weights_only=True)
    for epoch in range(2):
        a, b = (set(r["shards"][epoch]) for r in ranks)
        assert not a & b and a | b == set(range(N_SAMPLES))  # disjoint, and the whole set
        assert len(ranks[0]["shards"][epoch]) == len(ranks[1]["shards"][epoch]) == N_SAMPLES // WORLD
    assert ranks[0]["shards"][0] != ranks[0]["shards"][1]  # reshuffled each epoch
    for i in range(2):  # weight, bias
        mean = (torch.tensor(ranks[0]["local"][i]) + torch.tensor(ranks[1]["local"][i])) / 2
        assert not torch.allclose(torch.tensor(ranks[0]["local"][i]), torch.tensor(ranks[1]["local"][i]))
        for r in ranks:
            assert torch.allclose(torch.tensor(r["ddp"][i]), mean, rtol=1e-5, atol=1e-6)
