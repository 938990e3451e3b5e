"""Interrupting a real `clothcli explore` process (Ctrl-C, then SIGKILL) keeps every stored trial and
leaves a catalog that `clothcli data check` finds clean."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from explore_store import shared_store

from clothcli.cli.app import run
from clothcli.store.catalog import Catalog
from clothcli.store.recording import frame_count, is_partial, read_iteration

CLI = str(Path(sys.executable).with_name("clothcli"))
GARMENT = 2


@pytest.fixture(scope="session")
def built(tmp_path_factory):
    return shared_store(tmp_path_factory)


def _start(store) -> subprocess.Popen:
    """An exploration that never gets confident (threshold 1.0), so it runs until it is interrupted."""
    argv = [CLI, "--data", str(store.root), "explore", "--garment", str(GARMENT), "--tactile-model",
            str(store.tactile), "--depth-model", str(store.depth), "--rig", str(store.rig), "--threshold", "1.0",
            "--max-trials", "60", "--seed", "11"]
    return subprocess.Popen(argv, env={**os.environ, "COLUMNS": "100"}, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)


def _trial_files(store) -> list[Path]:
    """Finished files of exploration sessions (their folders are named g0002-e-...; the garment's
    collect session lies beside them)."""
    folder = store.root / "recordings" / f"g{GARMENT:04d}"
    return sorted(p for p in folder.glob(f"g{GARMENT:04d}-e-*/iter_*.h5") if not is_partial(p))


def _wait_for_trials(store, proc: subprocess.Popen, n: int, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while len(_trial_files(store)) < n and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None, proc.stderr.read().decode()
    assert len(_trial_files(store)) >= n, "no trial was stored in time"


def _explore_session(store) -> tuple[dict, list]:
    """The one exploration session and its trial records; each indexed trial's file is whole."""
    with Catalog.open(store.root) as catalog:
        (session,) = [s for s in catalog.sessions(GARMENT) if s["kind"] == "explore"]
        rows = sorted(catalog.iterations(session_id=session["session_id"]), key=lambda r: r.iteration_index)
        assert [r.iteration_index for r in rows] == list(range(len(rows)))
        recs = []
        for row in rows:
            path = catalog.iteration_path(row)
            rec = read_iteration(path)
            assert (rec.session_id, rec.outcome) == (session["session_id"], row.outcome)
            assert frame_count(path) == row.n_frames == rec.n_frames
            assert "explore_confident" in rec.attrs
            recs.append(rec)
        assert len(_trial_files(store)) == len(rows)  # every finished file has its row
    return session, recs


def test_ctrl_c_finishes_the_trial_in_flight_and_keeps_every_trial(built, tmp_path):
    store = built.copy(tmp_path)
    proc = _start(store)
    _wait_for_trials(store, proc, 2)
    seen = len(_trial_files(store))
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()
    assert "exploration interrupted" in err.decode()
    session, recs = _explore_session(store)
    assert session["status"] == "interrupted"
    assert seen <= len(recs) <= seen + 1  # the trial in flight was finished, nothing further started
    assert run(["--data", str(store.root), "data", "check"]) == 0


def test_sigkill_keeps_every_stored_trial_and_data_check_is_clean(built, tmp_path):
    store = built.copy(tmp_path)
    proc = _start(store)
    _wait_for_trials(store, proc, 1)
    time.sleep(0.3)  # somewhere inside the next trial
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=60)
    proc.stderr.close()
    assert proc.returncode == -signal.SIGKILL
    session, recs = _explore_session(store)
    assert session["status"] == "running" and len(recs) >= 1  # the dead process never marked it
    assert run(["--data", str(store.root), "data", "check"]) == 0
