"""Soak: SIGKILL real `clothcli collect` processes at random moments, some while `data check --fix` runs
beside them, and count what the store lost.

    .venv/bin/python bench/soak_kill.py --kills 100 [--seed 2018] [--data DIR] [--fix-every 0.5]
                                        [--targeted 0.3] [--tactile 160x120]

Rounds go on until `--kills` SIGKILLs have landed (a round whose collector finished first does not count).
Each round starts `clothcli collect` (a new session, or `--resume` of the unfinished one), waits until it
works on its iterations, and kills it: at a uniformly random moment (most rounds), or, for `--targeted` of
the rounds, at a random step of the commit of a random iteration (CLOTHCLI_FAULT=step:kill:n, the hook of
store/durable.py), since the commit's instants are too short for chance to hit often. In `--fix-every` of
the rounds a `clothcli data check --fix` runs beside the collector and is left to finish. After every round
the store is audited; at the end every session is resumed to its end, `data check --fix` runs once more, and
`data check --deep` must find nothing. Reported (all must be zero):

  lost        a finished file seen in an audit and gone later, or a catalog row whose file is missing
  unreadable  a file under a final name that does not read back whole (every frame decoded)
  orphaned    a temporary file of a dead writer left after the closing `data check --fix`
  unindexed   a finished file without a catalog row after the closing resume and `data check --fix`
  failed      a collect or data check run that ended with an error of its own (not killed by the soak)

A finished file waiting for its row right after a kill (killed between the rename and the COMMIT) is
allowed: `--resume` and `--fix` index it. The figure goes into the README (section "Crash safety").
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
CLI = str(Path(sys.executable).with_name("clothcli"))
STEPS = ("staged", "inserted", "renamed", "published", "commit", "committed")
PLANNED = 12  # iterations per session
GARMENTS = (11, 12, 13, 14, 15)


@dataclass
class Tally:
    lost: set[str] = field(default_factory=set)
    unreadable: set[str] = field(default_factory=set)
    orphaned: set[str] = field(default_factory=set)
    unindexed: set[str] = field(default_factory=set)
    failed: list[str] = field(default_factory=list)
    kills: Counter = field(default_factory=Counter)  # where the kills landed
    awaiting_index: int = 0  # finished files without a row right after a kill (allowed; indexed later)
    fix_beside: int = 0


def write_rig(folder: Path, tactile: tuple[int, int]) -> Path:
    from clothcli.rig.config import DEFAULT_RIG_PATH

    doc = yaml.safe_load(DEFAULT_RIG_PATH.read_text())
    doc["devices"]["tactile"]["width"], doc["devices"]["tactile"]["height"] = tactile
    path = folder / "soak_rig.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def finished_files(root: Path) -> dict[str, Path]:
    base = root / "recordings"
    if not base.is_dir():
        return {}
    return {str(p.relative_to(root)): p for p in base.rglob("iter_*.h5") if not p.name.startswith(".")}


def temp_files(root: Path) -> list[Path]:
    base = root / "recordings"
    return [p for p in base.rglob(".*.partial")] if base.is_dir() else []


def audit(root: Path, seen: dict[str, tuple[int, int]], tally: Tally) -> None:
    """After a round: nothing seen before is gone, every file reads whole, every row has its file."""
    from clothcli.errors import RecordingError
    from clothcli.store.catalog import Catalog
    from clothcli.store.recording import read_iteration, verify_frames

    files = finished_files(root)
    for rel in seen:
        if rel not in files:
            tally.lost.add(rel)
    for rel, path in files.items():
        stat = path.stat()
        key = (stat.st_size, stat.st_mtime_ns)
        if seen.get(rel) == key:
            continue
        if rel in seen:  # a finished file is never rewritten
            tally.lost.add(rel + " (rewritten)")
        try:
            read_iteration(path, frames=False)
            verify_frames(path, every_frame=True)
            seen[rel] = key
        except RecordingError:
            tally.unreadable.add(rel)
    if not (root / "catalog.sqlite").exists():
        return
    with Catalog.open(root, create=False) as catalog:
        rows = {r.path for r in catalog.iterations()}
    tally.lost |= {f"{rel} (row without file)" for rel in rows - set(files)}
    tally.awaiting_index += len(set(files) - rows)


def unfinished_session(root: Path) -> tuple[str, int] | None:
    from clothcli.store.catalog import Catalog

    if not (root / "catalog.sqlite").exists():
        return None
    with Catalog.open(root, create=False) as catalog:
        for s in catalog.sessions():
            if s["kind"] == "collect" and s["status"] != "finished":
                return s["session_id"], int(s["garment_id"])
    return None


def collect_args(root: Path, rig: Path, rng: np.random.Generator, round_no: int) -> list[str]:
    pending = unfinished_session(root)
    if pending is not None:
        session_id, garment = pending
        return [CLI, "--data", str(root), "collect", "--garment", str(garment), "--resume", session_id]
    garment = GARMENTS[round_no % len(GARMENTS)]
    return [CLI, "--data", str(root), "collect", "--garment", str(garment), "--iterations", str(PLANNED),
            "--seed", str(int(rng.integers(1 << 30))), "--rig", str(rig)]


def wait_until_working(root: Path, proc: subprocess.Popen, timeout_s: float = 120.0) -> None:
    """Until the process has made a file of its own (it is past start-up, in its iteration cycle)."""
    before = set(finished_files(root)) | {str(p) for p in temp_files(root)}
    deadline = time.monotonic() + timeout_s
    while proc.poll() is None and time.monotonic() < deadline:
        now = set(finished_files(root)) | {str(p) for p in temp_files(root)}
        if now - before:
            return
        time.sleep(0.005)


def one_round(root: Path, rig: Path, rng: np.random.Generator, round_no: int, args, tally: Tally) -> str:
    env = {**os.environ, "COLUMNS": "100"}
    targeted = rng.random() < args.targeted
    if targeted:
        step = STEPS[int(rng.integers(len(STEPS)))]
        env["CLOTHCLI_FAULT"] = f"{step}:kill:{int(rng.integers(1, 4))}"
    cmd = collect_args(root, rig, rng, round_no)
    err_file = tempfile.TemporaryFile(mode="w+")  # not a pipe: a full pipe would stall the collector
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=err_file, text=True)
    fix = None
    try:
        wait_until_working(root, proc)
        if rng.random() < args.fix_every:
            fix = subprocess.Popen([CLI, "--data", str(root), "data", "check", "--fix"], stdout=subprocess.DEVNULL,
                                   stderr=subprocess.PIPE, text=True, env={**os.environ, "COLUMNS": "100"})
            tally.fix_beside += 1
        if not targeted:
            time.sleep(float(rng.uniform(0.0, args.max_delay_s)))
            if proc.poll() is None:
                proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        err_file.seek(0)
        stderr = err_file.read()
        err_file.close()
    where = f"targeted at {env['CLOTHCLI_FAULT'].split(':')[0]}" if targeted else "random moment"
    if proc.returncode == -signal.SIGKILL:
        tally.kills[where] += 1
        outcome = f"killed ({where})"
    elif proc.returncode == 0:
        tally.kills["finished before the kill"] += 1
        outcome = "finished before the kill"
    else:
        tally.failed.append(f"collect exit {proc.returncode}: {(stderr.strip().splitlines() or [''])[-1]}")
        outcome = f"FAILED exit {proc.returncode}"
    if fix is not None:
        fix_err = fix.communicate(timeout=600)[1]
        if fix.returncode not in (0, 1):  # 1: it found damage it could not fix (counted by the audit below)
            tally.failed.append(f"data check --fix exit {fix.returncode}: {fix_err.strip()[-200:]}")
        outcome += " + data check --fix beside"
    return outcome


def close_out(root: Path, tally: Tally) -> None:
    """Resume every unfinished session to its end, fix once more, and count what is left."""
    from clothcli.store.catalog import Catalog

    while (pending := unfinished_session(root)) is not None:
        session_id, garment = pending
        done = subprocess.run([CLI, "--data", str(root), "collect", "--garment", str(garment), "--resume",
                               session_id], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if done.returncode != 0:
            tally.failed.append(f"closing resume of {session_id}: {done.stderr.strip()[-200:]}")
            break
    fix = subprocess.run([CLI, "--data", str(root), "data", "check", "--fix"], capture_output=True, text=True)
    if fix.returncode != 0:
        tally.failed.append(f"closing data check --fix exit {fix.returncode}")
    tally.orphaned |= {str(p.relative_to(root)) for p in temp_files(root)}
    with Catalog.open(root, create=False) as catalog:
        rows = {r.path for r in catalog.iterations()}
    tally.unindexed |= set(finished_files(root)) - rows
    deep = subprocess.run([CLI, "--data", str(root), "data", "check", "--deep"], capture_output=True, text=True)
    if deep.returncode != 0:
        tally.failed.append("closing data check --deep found errors:\n" + deep.stdout[-1500:])


def killed(tally: Tally) -> int:
    return sum(v for k, v in tally.kills.items() if k != "finished before the kill")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--kills", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2018)
    parser.add_argument("--data", type=Path, help="dataset folder (default: a new temporary one)")
    parser.add_argument("--fix-every", type=float, default=0.5, help="fraction of rounds with data check --fix")
    parser.add_argument("--targeted", type=float, default=0.3, help="fraction of kills at a commit step")
    parser.add_argument("--max-delay-s", type=float, default=3.0, help="random kills: up to this after start-up")
    parser.add_argument("--tactile", default="160x120", help="simulated GelSight size (WxH)")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    work = Path(tempfile.mkdtemp(prefix="clothcli-soak-"))
    root = args.data or work / "data"
    rig = write_rig(work, tuple(int(v) for v in args.tactile.split("x")))
    rng = np.random.default_rng(args.seed)
    tally, seen = Tally(), {}
    t0 = time.monotonic()
    round_no = 0
    while killed(tally) < args.kills and round_no < 3 * args.kills:
        outcome = one_round(root, rig, rng, round_no, args, tally)
        audit(root, seen, tally)
        round_no += 1
        print(f"round {round_no:3d} (kill {killed(tally)}/{args.kills}): {outcome}; {len(seen)} finished files, "
              f"lost {len(tally.lost)}, unreadable {len(tally.unreadable)}", flush=True)
    close_out(root, tally)
    audit(root, seen, tally)
    elapsed = time.monotonic() - t0
    print(f"\nsoak: {round_no} rounds, {killed(tally)} SIGKILLs of clothcli collect ({tally.fix_beside} with "
          f"data check --fix beside), {len(seen)} finished files, {elapsed / 60:.1f} min")
    for where, n in sorted(tally.kills.items()):
        print(f"  {where}: {n}")
    print(f"  finished files waiting for their row right after a kill (indexed later): {tally.awaiting_index}")
    for name in ("lost", "unreadable", "orphaned", "unindexed"):
        items = sorted(getattr(tally, name))
        print(f"{name}: {len(items)}" + (f"  {items[:5]}" if items else ""))
    print(f"failed: {len(tally.failed)}" + "".join(f"\n  {f}" for f in tally.failed[:5]))
    bad = tally.lost or tally.unreadable or tally.orphaned or tally.unindexed or tally.failed
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
