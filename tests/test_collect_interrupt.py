"""Ctrl-C (SIGINT) on a real `clothcli collect` process: stop cleanly, keep everything, say how to resume."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from collect_rigs import sim_rig_file

from clothcli.cli.app import run
from clothcli.store.catalog import Catalog
from clothcli.store.recording import is_partial

CLI = str(Path(sys.executable).with_name("clothcli"))


def _start(tmp_path):
    rig = sim_rig_file(tmp_path)
    root = tmp_path / "data"
    proc = subprocess.Popen([CLI, "--data", str(root), "collect", "--garment", "42", "--iterations", "30",
                             "--seed", "2", "--rig", str(rig)], env={**os.environ, "COLUMNS": "100"},
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not list(root.glob("recordings/g0042/*/iter_0000.h5")) and time.monotonic() < deadline:
        time.sleep(0.02)
    return proc, root


def _assert_clean_and_interrupted(root: Path, stderr: str):
    assert "resume with: clothcli collect --garment 42 --resume g0042-c-" in stderr and "Traceback" not in stderr
    with Catalog.open(root) as catalog:
        session = catalog.sessions(42)[0]
        assert session["status"] == "interrupted"
        rows = catalog.iterations(session_id=session["session_id"])
        assert 1 <= len(rows) < 30
        assert len(list(root.rglob("iter_*.h5"))) == len(rows)
        assert not [p for p in root.rglob("*") if is_partial(p)]
    assert run(["--data", str(root), "data", "check"]) == 0
    return session["session_id"], len(rows)


def test_ctrl_c_finishes_the_iteration_in_flight(tmp_path):
    proc, root = _start(tmp_path)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "stopping after the iteration in flight" in stderr
    session_id, done = _assert_clean_and_interrupted(root, stderr)
    assert run(["--data", str(root), "collect", "--garment", "42", "--resume", session_id,
                "--iterations", str(done + 1)]) == 0


def test_second_ctrl_c_abandons_the_iteration_and_leaves_no_partial_file(tmp_path):
    proc, root = _start(tmp_path)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130
    _assert_clean_and_interrupted(root, stderr)
