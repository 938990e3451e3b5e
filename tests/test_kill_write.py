"""SIGKILL a process while it writes iteration files: nothing half-written is ever visible or indexed.

A real subprocess writes real GelSight-sized iterations (20 frames of 480 x 640) through the library
and indexes each in the real catalog. It is killed four times: twice while it is held in the middle of
compressing a frame (so the kill is certainly mid-write, with a half-written temporary file open), twice
at a random moment (seeded), which may land between writes, mid-write, or between the rename and the
catalog insert.
"""

from __future__ import annotations

import hashlib
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

from clothcli.cli.app import run
from clothcli.store.catalog import Catalog
from clothcli.store.recording import read_iteration

TESTS_DIR = Path(__file__).resolve().parent
N_FRAMES, HEIGHT, WIDTH = 20, 480, 640
WRITER = f"""
import dataclasses, hashlib, itertools, sys, time
sys.path.insert(0, {str(TESTS_DIR)!r})
from factories import make_record
from clothcli.store import recording
from clothcli.store.catalog import Catalog

root, session_id, pause_at = sys.argv[1], sys.argv[2], int(sys.argv[3])
base = make_record(garment_id=42, session_id=session_id, n_frames={N_FRAMES}, height={HEIGHT}, width={WIDTH})
print("frames", hashlib.sha256(base.frames_rgb.tobytes()).hexdigest(), flush=True)
compress, state = recording._compress_frame, {{"iteration": 0, "frame": 0}}

def held_compress(frame, level):
    # in iteration 2, frame `pause_at`: announce and hold, so the test kills with the temp file half written
    state["frame"] += 1
    if pause_at >= 0 and state["iteration"] == 2 and state["frame"] == pause_at:
        print("paused", flush=True)
        time.sleep(600)
    return compress(frame, level)

recording._compress_frame = held_compress
cat = Catalog.open(root)
cat.ensure_garment(42, source="sim")
cat.create_session(session_id, 42, "collect", "test", seed=0, sensor_id="test-0", planned_iterations=None, config={{}})
for i in itertools.count():
    state.update(iteration=i, frame=0)
    rec = dataclasses.replace(base, iteration_index=i)
    # deflate: the held compressor above is the deflate codec's (the write protocol is the same for every codec)
    path = recording.write_iteration(cat.session_dir(42, session_id) / recording.iteration_filename(i), rec,
                                     frame_codec="deflate")
    cat.add_iteration(rec, path)
    print("indexed", i, flush=True)
"""


def _frames_hash(path: Path) -> str:
    rec = read_iteration(path)
    assert rec.n_frames == N_FRAMES
    return hashlib.sha256(rec.frames_rgb.tobytes()).hexdigest()


def _kill_one(root: Path, script: Path, session_id: str, pause_at: int, delay_s: float) -> str:
    proc = subprocess.Popen([sys.executable, str(script), str(root), session_id, str(pause_at)],
                            stdout=subprocess.PIPE, text=True)
    try:
        kind, digest = proc.stdout.readline().split()
        assert kind == "frames"
        while (line := proc.stdout.readline()) != "indexed 1\n":  # two iterations are finished and indexed
            assert line, "the writer died before writing two iterations"
        if pause_at >= 0:
            assert proc.stdout.readline() == "paused\n"
        else:
            time.sleep(delay_s)  # lands wherever the writer happens to be
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    return digest


def test_sigkill_mid_write_leaves_no_partial_file_and_a_clean_dataset(tmp_path, capsys):
    rng = random.Random(2018)
    root = tmp_path / "data"
    script = tmp_path / "writer.py"
    script.write_text(WRITER)
    plans = [("held", rng.randint(2, 15), 0.0), ("random", -1, rng.uniform(0.0, 0.6)),
             ("held", rng.randint(2, 15), 0.0), ("random", -1, rng.uniform(0.0, 0.6))]
    digests = {}
    for n, (_, pause_at, delay_s) in enumerate(plans):
        session_id = f"g0042-c-kill{n}"
        digests[session_id] = _kill_one(root, script, session_id, pause_at, delay_s)

    # no partial file under a final name: every finished file reads back whole, with the frames written
    for session_id, digest in digests.items():
        folder = root / "recordings" / "g0042" / session_id
        for path in folder.glob("iter_*.h5"):
            assert _frames_hash(path) == digest, path
    # the held kills were mid-write: a temp file is left, and the in-flight iteration has no final file
    for n, (kind, _, _) in enumerate(plans):
        folder = root / "recordings" / "g0042" / f"g0042-c-kill{n}"
        if kind == "held":
            assert len(list(folder.glob(".iter_0002.h5.*.partial"))) == 1
            assert not (folder / "iter_0002.h5").exists()

    # the catalog opens and every indexed iteration reads back intact
    with Catalog.open(root, create=False) as cat:
        rows = cat.iterations()
        for session_id in digests:
            indices = [r.iteration_index for r in rows if r.session_id == session_id]
            assert indices == list(range(len(indices))) and len(indices) >= 2
        for row in rows:
            assert _frames_hash(cat.iteration_path(row)) == digests[row.session_id]
        indexed = {cat.iteration_path(r).resolve() for r in rows}
    on_disk = {p.resolve() for p in (root / "recordings").rglob("iter_*.h5")}
    orphans = on_disk - indexed  # only a kill between the rename and the catalog insert makes one
    assert indexed <= on_disk and len(orphans) <= 2

    # data check: stray temp files are a warning (exit 0); an orphan, if a kill made one, is an error
    capsys.readouterr()
    assert run(["--data", str(root), "data", "check", "--deep"]) == (1 if orphans else 0)
    out = capsys.readouterr().out
    assert "stray_temp" in out and "warning" in out
    assert ("orphaned" in out) == bool(orphans)
    assert run(["--data", str(root), "data", "check", "--fix"]) == 0
    capsys.readouterr()
    assert run(["--data", str(root), "data", "check"]) == 0
    assert "0 error(s), 0 warning(s)" in capsys.readouterr().out
    assert not list((root / "recordings").rglob("*.partial"))
