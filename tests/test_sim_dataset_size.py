"""`clothcli sim dataset` never fills a disk by default (issue 18, item 1): no size, no start; the estimate
first; a disk too small refused before anything is written; a terminal asks (--yes skips the question)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pexpect
import pytest

import clothcli.collect.dataset as dataset_module
from clothcli.cli.app import run
from clothcli.store.catalog import Catalog

CLOTHCLI = str(Path(sys.executable).with_name("clothcli"))
TINY = ["--garments", "1", "--iterations", "1", "--tactile-size", "32x24", "--jobs", "1"]


@pytest.fixture
def no_collection(monkeypatch):
    """Fail at once if a collection would start (the landed code started 70 GB of it)."""

    def refuse(*args, **kwargs):
        raise AssertionError("a collection was started")

    monkeypatch.setattr(dataset_module, "run_dataset", refuse)


def _one_line(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    return err


def test_without_options_writes_nothing_and_says_what_to_pass(tmp_path, capsys, no_collection):
    scratch = tmp_path / "scratch"
    assert run(["--data", str(scratch), "sim", "dataset"]) == 2
    err = _one_line(capsys)
    for word in ("--preset", "--garments", "--iterations", "full", "small", "GB", "nothing was written"):
        assert word in err
    assert not scratch.exists()
    assert run(["--data", str(scratch), "sim", "dataset", "--garments", "3"]) == 2  # half a size is no size
    assert "--iterations" in _one_line(capsys) and not scratch.exists()


def test_the_estimate_is_printed_before_starting_and_bounds_what_is_written(tmp_path, capsys):
    root = tmp_path / "d"
    argv = ["--data", str(root), "sim", "dataset", "--garments", "2", "--iterations", "2", "--tactile-size",
            "160x120", "--jobs", "1"]
    assert run(argv) == 0
    out = capsys.readouterr().out
    estimate_line = next(line for line in out.splitlines() if "iterations to collect" in line)
    assert out.index(estimate_line) < out.index("simulated dataset")  # before the collection's summary
    assert "4 iterations to collect on 2 garments at 160x120" in estimate_line and "free" in estimate_line
    from clothcli.collect.dataset import estimate_dataset, iteration_bytes

    written = sum(p.stat().st_size for p in (root / "recordings").rglob("*.h5"))
    estimated = 4 * iteration_bytes((160, 120))
    assert written <= estimated <= 4 * written  # errs high (it guards the disk), but not absurdly
    with Catalog.open(root) as catalog:  # a re-run estimates only what is still missing
        jobs = dataset_module.dataset_jobs(root, 2, 3, None, 0, None, (160, 120))
        assert estimate_dataset(root, jobs, (160, 120), 1).iterations == 2 and len(catalog.iterations()) == 4


def test_a_disk_too_small_is_refused_in_one_line_before_anything_is_written(tmp_path, capsys, no_collection):
    """The real free space of this machine's disk: no disk holds 10^8 iterations at 640x480 (~1 EB)."""
    root = tmp_path / "huge"
    assert run(["--data", str(root), "sim", "dataset", "--garments", "100000", "--iterations", "1000"]) == 1
    err = _one_line(capsys)
    assert "not enough free space" in err and "free on" in err and "nothing was written" in err
    assert not root.exists()


def test_the_free_space_threshold(tmp_path, capsys, monkeypatch):
    """A mock of the free space only (`free_bytes`): setting a real disk's free space needs a mount, which
    only root may make. The small preset (48 iterations at 320x240) needs about 0.15 GB."""
    from clothcli.collect.dataset import iteration_bytes

    needed = 48 * iteration_bytes((320, 240))
    monkeypatch.setattr(dataset_module, "free_bytes", lambda folder: int(needed * 1.05))  # short of the margin
    root = tmp_path / "d"
    assert run(["--data", str(root), "sim", "dataset", "--preset", "small", "--jobs", "1"]) == 1
    assert "not enough free space" in _one_line(capsys)
    assert not root.exists()
    monkeypatch.setattr(dataset_module, "free_bytes", lambda folder: int(needed * 1.2))
    monkeypatch.setattr(dataset_module, "run_dataset", lambda jobs, *a, **k: [])  # enough space: it would start
    assert run(["--data", str(root), "sim", "dataset", "--preset", "small", "--jobs", "1"]) == 0


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs POSIX pseudo-terminals")
def test_a_terminal_confirms_and_yes_skips_the_question(tmp_path):
    root = tmp_path / "d"
    env = dict(os.environ, TERM="xterm-256color", COLUMNS="160")
    child = pexpect.spawn(CLOTHCLI, ["--data", str(root), "sim", "dataset", *TINY], env=env, encoding="utf-8",
                          timeout=60, dimensions=(40, 160))
    child.expect("iterations to collect")
    child.expect(r"start\? \[y/N\]")
    child.sendline("n")
    child.expect("nothing was written")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 1 and not root.exists()
    child = pexpect.spawn(CLOTHCLI, ["--data", str(root), "sim", "dataset", *TINY, "--yes"], env=env,
                          encoding="utf-8", timeout=120, dimensions=(40, 160))
    child.expect("simulated dataset")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0 and "start?" not in (child.before or "")
    with Catalog.open(root) as catalog:
        assert len(catalog.iterations()) == 1


def test_the_time_estimate_counts_each_garments_session_and_what_is_left(tmp_path):
    from clothcli.collect.dataset import GARMENT_SECONDS, GarmentJob, estimate_dataset

    def jobs(garments: int, iterations: int) -> list:
        return [GarmentJob(str(tmp_path / "new"), g, iterations, 0) for g in range(garments)]

    size = (320, 240)
    many = estimate_dataset(tmp_path / "new", jobs(24, 3), size, 1)
    few = estimate_dataset(tmp_path / "new", jobs(6, 12), size, 1)
    assert many.iterations == few.iterations == 72 and many.bytes == few.bytes
    assert many.seconds - few.seconds == pytest.approx(18 * GARMENT_SECONDS)  # 18 more garment sessions
    two = estimate_dataset(tmp_path / "new", jobs(24, 3), size, 2)
    assert two.seconds < many.seconds
    # a re-run counts only what is missing: a finished garment adds no session time
    root = tmp_path / "data"
    assert run(["--data", str(root), "sim", "dataset", *TINY, "--yes"]) == 0
    done = estimate_dataset(root, [GarmentJob(str(root), 1, 1, 0)], (32, 24), 1)  # (garment ids start at 1)
    assert done.iterations == 0 and done.seconds == 0.0
