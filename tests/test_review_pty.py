"""The interactive review as a person meets it: the real `clothcli` process on a real pseudo-terminal.

Keys go in one at a time (raw, no Enter); each test waits for the line the review prints only after a
verdict was committed, then checks the real SQLite catalog from outside the process.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
from pathlib import Path

import pexpect
import pytest
from review_fixtures import build_dataset

from clothcli.store.catalog import CATALOG_FILENAME, Catalog

CLOTHCLI = str(Path(sys.executable).with_name("clothcli"))
PROMPT = "quit > "

pytestmark = pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs POSIX pseudo-terminals")


def _spawn(root: Path, *args: str) -> pexpect.spawn:
    env = dict(os.environ, TERM="xterm-256color", COLUMNS="120", LINES="50")
    env.pop("CLOTHCLI_IMAGES", None)
    child = pexpect.spawn(CLOTHCLI, ["--data", str(root), "review", *args], env=env, encoding="utf-8",
                          dimensions=(50, 120), timeout=60)
    return child


def _history(root: Path, iteration_id: int) -> list[dict]:
    with Catalog.open(root, create=False) as catalog:
        return catalog.review_history(iteration_id)


def test_keys_in_verdicts_out_and_q_leaves_cleanly(tmp_path: Path) -> None:
    ids = build_dataset(tmp_path, n=3)
    child = _spawn(tmp_path, "--garment", "42")
    child.expect(PROMPT)
    assert "▀" in child.before, "the preview should be drawn in the terminal (half-cell pixels)"
    assert "preview: " in child.before
    child.send("v")
    child.expect("recorded valid for g0042-c-test/0")
    child.expect(PROMPT)
    child.send("n")
    child.expect("note")
    child.sendline("gel blurred")
    child.expect("note kept")
    child.expect(PROMPT)
    child.send("i")
    child.expect("recorded invalid for g0042-c-test/1")
    child.expect(PROMPT)
    child.send("\x1b[A")  # an arrow key is one unknown key, not three commands
    child.expect("unknown key")
    child.expect(PROMPT)
    child.send("b")  # back to iteration 1, decided a moment ago: its verdict shows
    child.expect(r"2/3\s+g0042-c-test/1")
    child.expect(r"invalid \(person\)")
    child.expect(PROMPT)
    child.send("v")  # change of mind: a new verdict, the old one stays in the history
    child.expect("recorded valid for g0042-c-test/1")
    child.expect(r"3/3\s+g0042-c-test/2")
    child.expect(PROMPT)
    child.send("q")
    child.expect("review stopped")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0

    first = _history(tmp_path, ids[0])
    assert [(r["verdict"], r["source"]) for r in first] == [("valid", "person")]
    second = _history(tmp_path, ids[1])
    assert [(r["verdict"], r["note"]) for r in second] == [("invalid", "gel blurred"), ("valid", "")]
    assert _history(tmp_path, ids[2]) == []
    with Catalog.open(tmp_path, create=False) as catalog:
        states = [catalog.iteration(i).review_state for i in ids]
    assert states == ["valid", "valid", "unreviewed"]


def test_sigkill_mid_session_keeps_every_confirmed_verdict(tmp_path: Path) -> None:
    ids = build_dataset(tmp_path, n=4)
    child = _spawn(tmp_path, "--all", "--no-images")
    child.expect(PROMPT)
    child.send("i")
    child.expect("recorded invalid")
    child.expect(PROMPT)
    child.send("v")
    child.expect("recorded valid")
    child.expect(PROMPT)
    os.kill(child.pid, signal.SIGKILL)
    child.expect(pexpect.EOF)
    child.close()
    assert child.signalstatus == signal.SIGKILL

    with sqlite3.connect(tmp_path / CATALOG_FILENAME) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    with Catalog.open(tmp_path, create=False) as catalog:
        assert [catalog.iteration(i).review_state for i in ids] == ["invalid", "valid", "unreviewed", "unreviewed"]


def test_unreviewed_queue_resumes_after_the_kill_and_ctrl_c_ends_cleanly(tmp_path: Path) -> None:
    """After a verdict, a new review of --unreviewed starts at the first iteration still undecided."""
    build_dataset(tmp_path, n=2)
    child = _spawn(tmp_path, "--no-images")
    child.expect(PROMPT)
    child.send("v")
    child.expect("recorded valid")
    os.kill(child.pid, signal.SIGKILL)
    child.expect(pexpect.EOF)
    child.close()
    again = _spawn(tmp_path, "--no-images")
    again.expect(r"1/1\s+g0042-c-test/1")
    again.expect(PROMPT)
    again.sendintr()  # Ctrl-C still interrupts in the review's key mode, and the terminal is given back
    again.expect("interrupted")
    again.expect(pexpect.EOF)
    again.close()
    assert again.exitstatus == 130


def test_without_a_tty_keys_are_read_as_lines_and_previews_are_paths(tmp_path: Path) -> None:
    ids = build_dataset(tmp_path, n=3)
    proc = subprocess.run([CLOTHCLI, "--data", str(tmp_path), "review"], input="v\ns\ni\n", text=True,
                          capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "▀" not in proc.stdout
    assert proc.stdout.count("preview: ") == 3
    for line in proc.stdout.splitlines():
        if line.startswith("preview: "):
            assert Path(line.removeprefix("preview: ")).suffix == ".png"
    assert "end of the queue" in proc.stdout
    with Catalog.open(tmp_path, create=False) as catalog:
        assert [catalog.iteration(i).review_state for i in ids] == ["valid", "unreviewed", "invalid"]


def test_an_unreadable_recording_can_still_be_judged(tmp_path: Path) -> None:
    """A damaged file shows one line instead of the preview; the review goes on and it can be marked invalid."""
    ids = build_dataset(tmp_path, n=2)
    damaged = tmp_path / "recordings" / "g0042" / "g0042-c-test" / "iter_0000.h5"
    damaged.write_bytes(b"truncated")
    proc = subprocess.run([CLOTHCLI, "--data", str(tmp_path), "review"], input="i\nv\n", text=True,
                          capture_output=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "cannot read the recording" in proc.stdout and "Traceback" not in proc.stdout + proc.stderr
    with Catalog.open(tmp_path, create=False) as catalog:
        assert [catalog.iteration(i).review_state for i in ids] == ["invalid", "valid"]
