"""A read-only dataset (an archive, a shared mount) is browsed with every command that only reads, and every
command that writes says the store is read-only (issue 18, item 7).

Really read-only, also for root: chmod does not stop root (it bypasses file permissions), so as root the
store is bind-mounted read-only inside a private mount namespace (`unshare -rm`; the kernel refuses every
write with EROFS, whoever asks). Without root, `chmod -R a-w` is real. All commands run in one process inside
that view of the store (tests/ro_commands.py), so the mount is made once.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from datasets import small_dataset

from clothcli.cli.app import run
from clothcli.schema import load_schema
from clothcli.store.catalog import CATALOG_FILENAME, Catalog

RUNNER = Path(__file__).with_name("ro_commands.py")


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _run_read_only(root: Path, commands: list[list[str]]) -> list[dict]:
    """Run each clothcli argv against `root` made read-only; [{code, out, err}] per command."""
    results = root.parent / "ro_results.json"
    spec = json.dumps({"root": str(root), "commands": commands, "results": str(results),
                       "cache_home": str(root.parent / "xdg-cache")})
    python = [sys.executable, str(RUNNER), spec]
    if os.geteuid() != 0:
        modes = {p: p.stat().st_mode for p in [root, *root.rglob("*")]}
        for p in modes:
            p.chmod(modes[p] & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
        try:
            proc = subprocess.run(python, capture_output=True, text=True, timeout=300)
        finally:
            for p, mode in modes.items():
                p.chmod(mode)
    else:
        if shutil.which("unshare") is None:
            pytest.skip("running as root without unshare(1): no way to make a folder read-only for root here")
        mount = 'mount --bind -o ro "$0" "$0" && exec "$@"'
        proc = subprocess.run(["unshare", "-rm", "sh", "-c", mount, str(root), *python], capture_output=True,
                              text=True, timeout=300)
        if proc.returncode != 0 and not results.exists():
            pytest.skip(f"root, and no private read-only mount is allowed here: {proc.stderr.strip()}")
    assert proc.returncode == 0 and results.exists(), proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads(results.read_text())


@pytest.fixture
def archived(tmp_path):
    root = tmp_path / "archive"
    small_dataset(root)
    schema = load_schema()
    with Catalog.open(root) as catalog:
        catalog.set_labels(42, {k: 0 for k in schema.keys()}, schema)
        ids = [r.id for r in catalog.iterations()]
    model = root.parent / "depth-model"  # a model trained before the store was archived
    assert run(["--data", str(root), "train", "depth", "--epochs", "1", "--workers", "0", "--batch", "4",
                "--device", "cpu", "--out", str(model)]) == 0
    assert not (root / f"{CATALOG_FILENAME}-wal").exists()  # closed cleanly: an archive has no WAL left
    return root, ids


def test_reading_commands_browse_a_read_only_store(archived, tmp_path):
    root, ids = archived
    before = _digest(root)
    out = tmp_path / "out"
    out.mkdir()
    session = "g0042-c-test"
    commands = [["data", "info"], ["data", "sessions"], ["data", "iterations", session], ["label", "--show"],
                ["label", "--show", "42"], ["label", "--history", "42"],
                ["label", "--export", str(out / "labels.csv")], ["data", "check"],
                ["show", str(ids[0]), "--out", str(out / "sheet.png"), "--no-images"],
                ["review", "--export", str(out / "sheets"), "--session", "g0043-c-test"],
                ["eval", str(root.parent / "depth-model"), "--workers", "0", "--json", str(out / "t2.json")]]
    results = _run_read_only(root, commands)
    for argv, r in zip(commands, results, strict=True):
        assert r["code"] == 0, (argv, r["err"])
    info = results[0]["out"]
    assert "42" in info and "43" in info and "5 file(s)" in results[7]["out"]
    assert "thickness" in results[4]["out"] and (out / "labels.csv").read_text().startswith("garment_id")
    assert (out / "sheet.png").is_file() and len(list((out / "sheets").glob("*.png"))) == 2
    assert json.loads((out / "t2.json").read_text())[0]["network"] == "depth"  # its cache went elsewhere
    assert _digest(root) == before


def test_writing_commands_say_the_store_is_read_only(archived, tmp_path):
    root, ids = archived
    before = _digest(root)
    csv = tmp_path / "labels.csv"
    csv.write_text("garment_id,thickness\n42,thin\n")
    commands = [["collect", "--garment", "42", "-n", "1"], ["label", "42", "thickness=1"],
                ["label", "--import", str(csv)], ["review", "--set", "valid", str(ids[0])],
                ["review", "--accept-auto"], ["data", "reindex"], ["data", "check", "--fix"],
                ["sim", "dataset", "--preset", "small", "--yes"], ["train", "depth", "--epochs", "1"]]
    results = _run_read_only(root, commands)
    for argv, r in zip(commands, results, strict=True):
        err = r["err"].strip()
        assert r["code"] == 1, (argv, r)
        assert len(err.splitlines()) == 1 and "read-only" in err and "not a readable catalog" not in err, (argv, err)
    assert _digest(root) == before
