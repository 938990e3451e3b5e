"""CLI start-up: wall time of `clothcli --help` and of `clothcli data info` on a small store, each the
minimum over repeats (the least noise a shared machine allows), as new processes the way a user runs them;
wall time and the process's own CPU time (which other load on a shared machine does not inflate).

    .venv/bin/python bench/bench_startup.py [--repeats 15] [--against SRC]

`--against SRC` times another checkout's clothcli (e.g. `git worktree add /tmp/base 64d1c6a`) with this
venv's Python in the same run, alternating, for a side-by-side figure.
"""

from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def _make_store(root: Path) -> None:
    sys.path.insert(0, str(HERE / "tests"))
    from learn_store import make_learn_store

    make_learn_store(root, n_garments=3, iterations=2, n_frames=4)


def _cmd(src: Path | None, args: list[str]) -> tuple[list[str], dict]:
    env = dict(os.environ)
    code = "import sys; from clothcli.cli.app import main; sys.argv[0] = 'clothcli'; main()"
    if src is not None:
        env["PYTHONPATH"] = str(src)
    return [sys.executable, "-c", code, *args], env


def best_s(src: Path | None, args: list[str], repeats: int, cwd: Path) -> tuple[float, float]:
    """(min wall s, min CPU s of the child: user + system) over `repeats` runs. `cwd` must not be a checkout:
    `python -c` puts the working folder first on sys.path."""
    cmd, env = _cmd(src, args)
    wall = cpu = float("inf")
    for _ in range(repeats):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        subprocess.run(cmd, env=env, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
        wall = min(wall, time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = min(cpu, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--against", type=Path, help="another clothcli checkout to time beside this one")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        store = Path(tmp) / "data"
        _make_store(store)
        sources = [("this checkout", None)] + ([(str(args.against), args.against)] if args.against else [])
        print(f"{'command':<28}" + "".join(f"{name:>24}" for name, _ in sources))
        for label, argv in (("clothcli --help", ["--help"]), ("clothcli data info", ["--data", str(store), "data",
                                                                                     "info"])):
            cells = ["{:.3f} s ({:.3f} CPU)".format(*best_s(src, argv, args.repeats, Path(tmp))) for _, src in sources]
            print(f"{label:<28}" + "".join(f"{c:>24}" for c in cells))
    print(f"(minimum of {args.repeats} runs each, wall and the child's CPU time; on a loaded machine the CPU "
          f"time is the better measure; load average now {os.getloadavg()[0]:.1f})")


if __name__ == "__main__":
    main()
