"""SIGKILL of a real `clothcli collect` process at ten random moments: nothing finished is lost or damaged.

After every kill: each indexed iteration's file opens and agrees with its row, no temporary file sits
under a final name, `clothcli data check` finds no error but the one documented crash state (a finished file
whose row a kill before the COMMIT lost: an orphan, an error that `--fix` or `--resume` indexes), and
`--resume` continues the same session (same seed, same sensor) until it is complete.
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from collect_rigs import sim_rig_file

from clothcli.cli.app import run
from clothcli.store.catalog import Catalog
from clothcli.store.recording import frame_count, is_partial, read_iteration

CLI = str(Path(sys.executable).with_name("clothcli"))
PLANNED = 14


def _check_intact(root: Path, after_resume: bool = False) -> tuple[str | None, int, set[str]]:
    """(session id, iterations indexed, unindexed finished files) after a kill, asserting that everything
    stored is whole."""
    with Catalog.open(root) as catalog:
        sessions = catalog.sessions(42)
        assert len(sessions) <= 1
        if not sessions:
            return None, 0, set()
        session_id = sessions[0]["session_id"]
        rows = catalog.iterations(session_id=session_id)
        assert [r.iteration_index for r in rows] == list(range(len(rows)))  # no gaps
        for row in rows:
            path = catalog.iteration_path(row)
            rec = read_iteration(path)
            assert (rec.session_id, rec.iteration_index, rec.outcome) == (session_id, row.iteration_index, row.outcome)
            assert frame_count(path) == row.n_frames == rec.n_frames
        finals = {p.name for p in catalog.root.rglob("iter_*.h5") if not is_partial(p)}
        indexed = {catalog.iteration_path(r).name for r in rows}
        assert indexed <= finals  # never a row without its file
        # A kill between the rename and the COMMIT leaves the one documented crash state: the next
        # iteration's finished file without its row (`--resume` indexes it). Nothing else may be unindexed.
        allowed = set() if after_resume else {f"iter_{len(rows):04d}.h5"}
        assert finals - indexed <= allowed, sorted(finals - indexed)
    return session_id, len(rows), finals - indexed


def _files(root: Path) -> int:
    folder = root / "recordings" / "g0042"
    return sum(1 for _ in folder.rglob("*")) if folder.is_dir() else 0


def _wait_until_writing(root: Path, proc: subprocess.Popen, timeout_s: float = 60.0) -> None:
    """Until the process creates its next file (staged, temporary or final), or exits."""
    before, deadline = _files(root), time.monotonic() + timeout_s
    while _files(root) == before and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)


def test_sigkill_at_random_moments_then_resume(tmp_path, capsys):
    rig = sim_rig_file(tmp_path, name="rig.yaml")
    root = tmp_path / "data"
    rng = np.random.default_rng(20180521)
    env = {**os.environ, "COLUMNS": "100"}
    session_id, done_before = None, 0
    kills_after_progress = 0
    for _ in range(10):
        if session_id is None:
            args = ["--garment", "42", "--iterations", str(PLANNED), "--seed", "9", "--rig", str(rig)]
        else:
            args = ["--garment", "42", "--resume", session_id]
        proc = subprocess.Popen([CLI, "--data", str(root), "collect", *args], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        _wait_until_writing(root, proc)  # start-up (imports) takes seconds; kill inside the iteration cycle
        time.sleep(float(rng.uniform(0.0, 1.5)))
        finished = proc.poll() is not None
        if not finished:
            proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=60)
        finished = finished or proc.returncode == 0  # it may complete between poll() and the kill
        assert finished or proc.returncode == -signal.SIGKILL, proc.stderr.read().decode()
        proc.stderr.close()
        session_id, done, orphans = _check_intact(root)
        capsys.readouterr()
        assert run(["--data", str(root), "data", "check"]) == (1 if orphans else 0)  # the orphan is an error
        out = capsys.readouterr().out
        assert f"{1 if orphans else 0} error(s)" in out and ("orphaned" in out) == bool(orphans)  # (a dead
        # writer's temporary file is a warning)
        kills_after_progress += int(done > done_before)
        done_before = done
        if done >= PLANNED:
            break
    assert kills_after_progress >= 3  # the kills fell mid-session, between and inside iterations
    assert run(["--data", str(root), "collect", "--garment", "42", "--resume", session_id]) == 0
    assert _check_intact(root, after_resume=True) == (session_id, PLANNED, set())
    with Catalog.open(root) as catalog:
        assert catalog.session(session_id)["status"] == "finished"
        assert not [p for p in catalog.root.rglob("*") if is_partial(p)]  # resume cleared dead writers' temps
    assert run(["--data", str(root), "data", "check"]) == 0
