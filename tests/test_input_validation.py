"""Every input of issue 18's item 5 is checked at the edge: one clear line, a non-zero exit, nothing written,
no traceback (seeds 0 <= s < 2^32, GelSight sizes within the sensor, --data a folder, a terminal of 0
columns). The corrupt-recording case of item 5 belongs to the training data path (issue 14)."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pexpect
import pytest
from review_fixtures import build_dataset

from clothcli.cli.app import run

CLOTHCLI = str(Path(sys.executable).with_name("clothcli"))
SIM_TINY = ["sim", "dataset", "--garments", "1", "--iterations", "1", "--jobs", "1"]


def _refused(capsys, root: Path, argv: list[str], *words: str) -> None:
    code = run(["--data", str(root), *argv])
    captured = capsys.readouterr()
    assert code not in (0, None), captured.out
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, err


@pytest.mark.parametrize("argv, words", [
    (["collect", "--garment", "1", "--seed", "-5", "-n", "1"], ["--seed", "0 <= s < 2^32", "-5"]),
    (["collect", "--garment", "1", "--seed", "99999999999999999999999", "-n", "1"], ["--seed", "2^32"]),
    (["collect", "--garment", "1", "--seed", str(2**32), "-n", "1"], ["--seed"]),
    ([*SIM_TINY, "--seed", "-1"], ["--seed", "-1"]),
    ([*SIM_TINY, "--seed", str(2**40)], ["--seed"]),
    (["train", "tactile", "--seed", "-1"], ["--seed"]),
])
def test_seeds_outside_0_to_2_32_are_one_line(tmp_path, capsys, argv, words):
    _refused(capsys, tmp_path / "d", argv, *words)
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("size, words", [
    ("1x1", ["--tactile-size 1x1", "32x24", "640x480"]),
    ("100000x100000", ["--tactile-size 100000x100000", "640x480"]),
    ("641x480", ["640x480"]),
    ("320x0", ["320x0"]),
    ("320", ["320x240"]),
    ("axb", ["320x240"]),
])
def test_gelsight_sizes_outside_the_sensor_are_one_line(tmp_path, capsys, size, words):
    _refused(capsys, tmp_path / "d", [*SIM_TINY, "--tactile-size", size], *words)
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("argv", [
    ["collect", "--garment", "1", "-n", "1"],
    ["data", "info"],
    ["label", "1", "thickness=1", "--new"],
    ["sim", "dataset", "--preset", "small"],
    ["train", "depth"],
])
def test_data_that_is_a_file_is_one_line(tmp_path, capsys, argv):
    afile = tmp_path / "afile"
    afile.write_bytes(b"not a dataset")
    _refused(capsys, afile, argv, "afile", "not a dataset folder")
    assert afile.read_bytes() == b"not a dataset"


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="needs POSIX pseudo-terminals")
def test_interactive_review_on_a_terminal_of_0_columns(tmp_path):
    """`script -qc "clothcli review" /dev/null` gives a terminal that reports 0 x 0 cells: textile-image divided
    by it. The review runs without pictures there (their paths are printed) and keys still work."""
    build_dataset(tmp_path, n=2)
    env = dict(os.environ, TERM="xterm-256color")
    for key in ("COLUMNS", "LINES", "CLOTHCLI_IMAGES"):
        env.pop(key, None)
    child = pexpect.spawn(CLOTHCLI, ["--data", str(tmp_path), "review"], env=env, encoding="utf-8",
                          dimensions=(0, 0), timeout=60)
    child.expect("quit > ")
    assert "preview: " in child.before and "Traceback" not in child.before
    child.send("v")
    child.expect("recorded valid")
    child.expect("quit > ")
    child.send("q")
    child.expect(pexpect.EOF)
    child.close()
    assert child.exitstatus == 0 and "Traceback" not in (child.before or "")


def test_review_set_refuses_a_verdict_on_an_unreadable_recording(tmp_path, capsys):
    """A verdict records what a person saw in the recording; on a damaged file, all or none: none."""
    from clothcli.store.catalog import Catalog

    ids = build_dataset(tmp_path, n=3)
    with Catalog.open(tmp_path) as catalog:
        damaged = catalog.iteration_path(catalog.iteration(ids[1]))
    damaged.write_bytes(damaged.read_bytes()[:4000])  # a truncated copy
    _refused(capsys, tmp_path, ["review", "--set", "valid", str(ids[0]), str(ids[1])], "cannot be read",
             "g0042-c-test/1", "data check")
    with Catalog.open(tmp_path) as catalog:
        assert all(catalog.review_history(i) == [] for i in ids)
    assert run(["--data", str(tmp_path), "review", "--set", "invalid", str(ids[0]), str(ids[2])]) == 0
