"""DDP as documented: `torchrun --nproc_per_node 2 clothcli train ...`, two CPU processes on gloo.

Real processes: torchrun starts both ranks, they rendezvous on loopback and average gradients.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import torch
from learn_store import make_learn_store

from clothcli.learn.checkpoint import load_checkpoint
from clothcli.learn.datasets import collect_samples
from clothcli.learn.splits import Split
from clothcli.learn.train import partition
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog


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
    with Catalog.open(root) as catalog:
        samples = collect_samples(catalog, load_schema(), "depth")
    n_train = len(partition(samples, Split.from_dict(doc["split"]))["train"])
    assert doc["counts"]["train"] == n_train
    assert all(torch.isfinite(v).all() for v in doc["model_state"].values() if v.is_floating_point())
    assert proc.stdout.count("depth model") == 1  # only rank 0 reports
