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
    """Both Ctrl-Cs land while iteration 1 is certainly in flight: held (CLOTHCLI_FAULT) with its file
    staged under its temporary name. The first would let it finish; the second abandons it."""
    rig = sim_rig_file(tmp_path)
    root = tmp_path / "data"
    env = {**os.environ, "COLUMNS": "100", "CLOTHCLI_FAULT": "staged:pause=60:2"}
    proc = subprocess.Popen([CLI, "--data", str(root), "collect", "--garment", "42", "--iterations", "30",
                             "--seed", "2", "--rig", str(rig)], env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    seen = []
    for line in proc.stderr:  # until iteration 1 is held mid-commit
        seen.append(line)
        if "clothcli-fault: paused at staged" in line:
            break
    assert [p for p in root.rglob("*") if is_partial(p)], "".join(seen)  # its temporary file is there
    proc.send_signal(signal.SIGINT)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    _, rest = proc.communicate(timeout=60)
    stderr = "".join(seen) + rest
    assert proc.returncode == 130
    assert "iteration 1 was abandoned (no file)" in stderr
    session_id, done = _assert_clean_and_interrupted(root, stderr)
    assert done == 1  # iteration 0 only: the abandoned one has neither a row nor a file
    assert not list(root.rglob("iter_0001.h5"))
