"""SIGTERM, SIGINT and SIGHUP end a command and every process it started, and leave what it did resumable
(issue 18, item 2). Each test runs the real `clothcli` process, signals it mid-run, and checks from /proc
that none of its descendants (workers, DataLoader workers, the resource tracker) survives it."""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest
from icra18_fixture import write_icra18_fixture
from learn_store import make_learn_store
from proc_tree import alive, descendants, wait_until

from clothcli.cli.app import run
from clothcli.learn.checkpoint import load_checkpoint
from clothcli.store.catalog import CATALOG_FILENAME, Catalog

CLOTHCLI = str(Path(sys.executable).with_name("clothcli"))
pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")


def _start(tmp_path: Path, *argv: str) -> subprocess.Popen:
    log = (tmp_path / "out.log").open("w")
    return subprocess.Popen([CLOTHCLI, *argv], stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                            env=dict(os.environ, COLUMNS="160", PYTHONFAULTHANDLER="1"))


def _indexed(root: Path) -> int:
    try:
        with sqlite3.connect(f"file:{root / CATALOG_FILENAME}?mode=ro", uri=True, timeout=1) as conn:
            return conn.execute("SELECT COUNT(*) FROM iterations").fetchone()[0]
    except sqlite3.Error:
        return 0


def _signal_when(proc: subprocess.Popen, ready, sig: int, timeout_s: float = 120) -> dict[int, str]:
    """Wait until `ready(children)`, send `sig`, wait for the process to end; every child seen meanwhile."""
    seen: dict[int, str] = {}

    def check():
        seen.update(descendants(proc.pid))
        assert proc.poll() is None, f"ended before the signal (exit {proc.returncode})"
        return ready(seen)

    wait_until(check, timeout_s, "the command to get going")
    proc.send_signal(sig)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)  # faulthandler prints every thread's stack into the log
        proc.wait(timeout=30)
        raise AssertionError(f"still running 60 s after signal {sig}") from None
    return seen


def _no_child_survives(children: dict[int, str]) -> None:
    wait_until(lambda: not alive(children), 10, f"children {alive(children)} to end")


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])  # SIGHUP: the import test below
def test_sim_dataset_stops_its_workers_and_can_be_completed(tmp_path, sig):
    root = tmp_path / "d"
    argv = ["--data", str(root), "sim", "dataset", "--garments", "2", "--iterations", "12", "--tactile-size",
            "32x24", "--jobs", "2"]
    proc = _start(tmp_path, *argv)
    children = _signal_when(proc, lambda seen: len(seen) >= 3 and _indexed(root) >= 1, sig)
    log = (tmp_path / "out.log").read_text()
    assert proc.returncode == 128 + sig, log
    assert len(children) >= 3  # two workers and the resource tracker
    _no_child_survives(children)
    log = (tmp_path / "out.log").read_text()  # the resource tracker writes here until it ends
    assert "run the same command again" in log and "leaked" not in log
    with Catalog.open(root) as catalog:
        done = len(catalog.iterations())
        assert 0 < done < 24 and all(s["status"] != "running" for s in catalog.sessions())
    assert not list(root.rglob("*.partial"))  # every worker finished its iteration in flight
    assert run(["--data", str(root), "data", "check"]) == 0
    if sig == signal.SIGTERM:  # resumable: the same command completes the dataset
        assert run(argv) == 0
        with Catalog.open(root) as catalog:
            assert len(catalog.iterations()) == 24


def test_training_ends_its_dataloader_workers_and_resumes(tmp_path):
    root = make_learn_store(tmp_path / "d", n_garments=4, iterations=4)
    out = tmp_path / "model"
    proc = _start(tmp_path, "--data", str(root), "train", "tactile", "--epochs", "500", "--workers", "2",
                  "--batch", "4", "--device", "cpu", "--out", str(out))
    children = _signal_when(proc, lambda seen: len(seen) >= 2 and (out / "model.pt").exists(), signal.SIGTERM)
    assert proc.returncode == 143, (tmp_path / "out.log").read_text()
    _no_child_survives(children)
    epochs = int(load_checkpoint(out / "model.pt")["epoch"]) + 1
    assert not list(out.glob(".*.partial"))
    assert run(["--data", str(root), "train", "tactile", "--epochs", str(epochs + 1), "--workers", "0", "--batch",
                "4", "--device", "cpu", "--out", str(out), "--resume"]) == 0
    assert int(load_checkpoint(out / "model.pt")["epoch"]) + 1 == epochs + 1


def test_import_ends_its_workers_on_a_hangup_and_a_rerun_completes(tmp_path):
    fx = write_icra18_fixture(tmp_path / "Data_ICRA18", trials_per_cloth=5, broken=False)
    store = tmp_path / "store"
    argv = ["data", "import-icra18", str(fx.root), "--data", str(store), "--jobs", "2"]
    proc = _start(tmp_path, *argv)
    children = _signal_when(proc, lambda seen: len(seen) >= 3 and _indexed(store) >= 1, signal.SIGHUP)
    assert proc.returncode == 128 + signal.SIGHUP, (tmp_path / "out.log").read_text()
    _no_child_survives(children)
    assert run(argv) == 0
    with Catalog.open(store) as catalog:
        assert len(catalog.iterations()) == len(fx.trials)


def test_a_signal_that_lands_where_python_ignores_exceptions_is_delivered_again(tmp_path):
    """A DataLoader forks its workers; a signal handled inside an at-fork hook raises where Python only prints
    "Exception ignored" and runs on. The signal is sent again, so the command still stops."""
    script = tmp_path / "fork.py"
    script.write_text(
        "import os, signal, time\n"
        "from clothcli.children import stop_signals_as_interrupt\n"
        "def hook():\n"
        "    os.kill(os.getpid(), signal.SIGTERM)\n"
        "    for _ in range(100000):\n"
        "        pass  # the handler runs in here\n"
        "os.register_at_fork(after_in_parent=hook)\n"
        "received = []\n"
        "try:\n"
        "    with stop_signals_as_interrupt(received):\n"
        "        pid = os.fork()\n"
        "        if pid == 0:\n"
        "            os._exit(0)\n"
        "        os.waitpid(pid, 0)\n"
        "        time.sleep(20)\n"
        "    print('ran on')\n"
        "except KeyboardInterrupt:\n"
        "    print('stopped by', received[0])\n")
    started = time.monotonic()
    proc = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=60)
    assert proc.stdout.strip() == f"stopped by {int(signal.SIGTERM)}", proc.stdout + proc.stderr
    assert time.monotonic() - started < 15  # during the 20 s sleep, not after it


def test_a_command_the_suite_starts_can_be_interrupted_even_when_the_suite_was_started_in_the_background():
    """conftest.py: a background job inherits SIGINT ignored; the Ctrl-C tests need their child to receive it."""
    child = subprocess.run([sys.executable, "-c", "import signal; print(signal.getsignal(signal.SIGINT) == "
                            "signal.default_int_handler)"], capture_output=True, text=True, check=True)
    assert child.stdout.strip() == "True"
