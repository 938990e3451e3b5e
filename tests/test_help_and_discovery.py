"""Finding your way (issue 18, item 9): help texts that promise what exists, `infer` without --model, a
`data check` that suggests only what --fix does, and README commands that run as written."""

from __future__ import annotations

import os
import re
import shlex
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from datasets import small_dataset
from learn_store import make_learn_store

from clothcli.cli.app import app, run
from clothcli.store.catalog import Catalog

README = Path(__file__).resolve().parent.parent / "README.md"


def _commands(group=None, path=()):
    """Every (command path) of the app, groups included."""
    import typer

    group = group or typer.main.get_command(app)
    yield path
    for name, cmd in getattr(group, "commands", {}).items():
        yield from _commands(cmd, (*path, name))


def _help(capsys, *path: str) -> str:
    assert run([*path, "--help"]) == 0
    return capsys.readouterr().out


@pytest.fixture(autouse=True)
def _wide(monkeypatch):
    monkeypatch.setenv("COLUMNS", "220")


def test_no_help_text_shows_a_bool_placeholder(capsys):
    paths = list(_commands())
    assert len(paths) > 15
    for path in paths:
        text = _help(capsys, *path)
        assert "<bool>" not in text, path
        assert "--help" in text


def test_required_options_are_marked_and_device_defaults_agree(capsys):
    explore = _help(capsys, "explore")
    assert re.search(r"--garment\b.*required unless\s+--evaluate", explore, re.S)
    assert re.search(r"--tactile-model.*\[required\]", explore)
    assert re.search(r"--preset\b.*Required unless --garments and\s+--iterations", _help(capsys, "sim", "dataset"),
                     re.S)
    for command in ("train", "eval"):
        assert re.search(r"--device .*\[default: auto\]", _help(capsys, command)), command


def test_sim_help_promises_only_commands_that_exist(capsys):
    text = _help(capsys, "sim")
    import typer

    sim = typer.main.get_command(app).commands["sim"]
    assert sorted(sim.commands) == ["dataset", "review"]
    summary = sim.help or ""
    assert "renders" not in summary and "garments," not in summary and "sim dataset" in summary
    assert "sim review" in summary
    assert "dataset" in text and "review" in text


def test_infer_uses_the_datasets_one_tactile_model_by_default(tmp_path, capsys):
    root = make_learn_store(tmp_path / "data", n_garments=3, iterations=2)
    with Catalog.open(root) as catalog:
        recording = root / catalog.iterations()[0].path
    assert run(["--data", str(root), "infer", str(recording)]) == 1
    assert "no tactile model in" in capsys.readouterr().err
    base = ["--data", str(root), "train"]
    for network in ("tactile", "depth"):  # a depth model does not count: it predicts no properties
        assert run([*base, network, "--epochs", "1", "--workers", "0", "--batch", "4", "--device", "cpu"]) == 0
    capsys.readouterr()
    assert run(["--data", str(root), "infer", str(recording), "--json"]) == 0
    assert '"predictions"' in capsys.readouterr().out
    shutil.copytree(root / "models" / "tactile", root / "models" / "tactile-2")
    assert run(["--data", str(root), "infer", str(recording)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "2 tactile models" in err and "--model" in err


def test_check_does_not_suggest_a_fix_that_fix_refuses(tmp_path, capsys):
    """A copied session folder: its files are iterations the index already holds for the originals."""
    small_dataset(tmp_path)
    original = tmp_path / "recordings" / "g0042" / "g0042-c-test"
    shutil.copytree(original, original.with_name("g0042-c-test copy"))
    assert run(["--data", str(tmp_path), "data", "check"]) == 1
    out = capsys.readouterr().out
    findings = [line for line in out.splitlines() if "copy" in line]
    assert findings and all("--fix" not in line for line in findings)
    assert "duplicate" in out and "move it out of" in out
    assert run(["--data", str(tmp_path), "data", "check", "--fix"]) == 1
    out = capsys.readouterr().out
    assert "not indexed" not in out and "nothing to fix" in out


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_the_readmes_torchrun_command_works_on_a_store_that_has_a_model(tmp_path):
    (line,) = [m for m in re.findall(r"`(torchrun [^`]+)`", README.read_text())]
    root = make_learn_store(tmp_path / "DATA", n_garments=3, iterations=2)
    assert run(["--data", str(root), "train", "tactile", "--epochs", "1", "--workers", "0", "--batch", "4",
                "--device", "cpu"]) == 0  # the store's model, in the default folder
    argv = shlex.split(line.replace("DATA", str(root)).replace(".venv/bin/clothcli",
                                                                 str(Path(sys.executable).with_name("clothcli"))))
    assert argv[:3] == ["torchrun", "--nproc_per_node", "2"]
    cmd = [sys.executable, "-m", "torch.distributed.run", *argv[1:3], "--master_addr", "127.0.0.1",
           "--master_port", str(_free_port()), *argv[3:], "--epochs", "1", "--batch", "4", "--workers", "0"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "COLUMNS": "100"}
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    assert len(list((root / "models").glob("*/model.pt"))) == 2


def _readme_commands() -> list[str]:
    """Every `clothcli ...` command line of the README's code blocks (continuations joined), less the
    synopsis lines that show alternatives ([...], a|b)."""
    text = README.read_text()
    out = []
    for block in re.findall(r"```(?:bash)?\n(.*?)```", text, re.S):
        for line in block.replace("\\\n", " ").splitlines():
            line = line.split("  #")[0].strip()
            if re.match(r"^(\.venv/bin/)?clothcli ", line) and "[" not in line and " | " not in line:
                out.append(line)
    return out


def test_every_readme_command_parses_as_written(capsys):
    """Each command's options and subcommands exist (parsed up to --help, which click handles eagerly)."""
    commands = _readme_commands()
    assert len(commands) >= 25
    for line in commands:
        argv = shlex.split(line)[1:]
        code = run([*argv, "--help"])
        captured = capsys.readouterr()
        assert code == 0 and "Usage" in captured.out, (line, captured.err)
