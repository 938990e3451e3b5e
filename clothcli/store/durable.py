"""The one way the project writes a file that must survive a crash: temp file, fsync, rename, fsync folder.

Every file written atomically (iteration recordings, model checkpoints, the label CSV export, split
files, the contact index, the metrics log) goes through `stage` + `publish` (or `atomic_write`, both in
one). The temporary file lies in the final folder under `.<name>.<pid>.partial`: the pid says which
process writes it, so `data check --fix` and `collect --resume` can tell a live writer's file (left
alone) from a dead writer's (removed). A crash leaves either no file under the final name or the whole
file; after `publish` returns, the rename itself is on the disk too (the folder is fsynced).

`fault_point(step)` lets tests (and `bench/soak_kill.py`) kill, fail or pause a real process at a
named step of a write: the environment variable `CLOTHCLI_FAULT=step:action[:n]` (action `kill`,
`raise`, or `pause=SECONDS`; `n`: at the n-th time the step is reached, default the first). It costs one
dictionary lookup when unset.
"""

from __future__ import annotations

import errno
import os
import re
import signal
import sys
import time
from collections.abc import Callable
from pathlib import Path

TEMP_SUFFIX = ".partial"
_TEMP_RE = re.compile(r"^\.(?P<final>.+)\.(?P<pid>\d+)\.partial$")
FAULT_ENV = "CLOTHCLI_FAULT"
_fault_counts: dict[str, int] = {}


class InjectedFault(OSError):
    """The failure `CLOTHCLI_FAULT=step:raise` injects (an OSError, as a failing disk gives)."""


def fsync_path(path: str | Path) -> None:
    """Flush a file's data, or a folder's entries (after a rename into it), to the disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def temp_path(final: str | Path, pid: int | None = None) -> Path:
    """Where `final` is written before it is published: `.<name>.<pid>.partial` beside it."""
    final = Path(final)
    return final.with_name(f".{final.name}.{os.getpid() if pid is None else int(pid)}{TEMP_SUFFIX}")


def is_temp(path: Path) -> bool:
    return Path(path).name.endswith(TEMP_SUFFIX)


def final_of(temp: Path) -> Path | None:
    """The final path a temporary file stands for, None for a name this module did not make."""
    m = _TEMP_RE.match(Path(temp).name)
    return Path(temp).with_name(m.group("final")) if m else None


def writer_pid(temp: Path) -> int | None:
    m = _TEMP_RE.match(Path(temp).name)
    return int(m.group("pid")) if m else None


def writer_alive(temp: Path) -> bool:
    """Whether the process named in a temporary file's name still runs (then the write is in progress)."""
    pid = writer_pid(temp)
    if pid is None:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


def stage(final: str | Path, write: Callable[[Path], None], pid: int | None = None) -> Path:
    """Write a file's content under its temporary name with `write(temp)` and fsync it; returns the temp path.

    On any failure the temporary file is removed and the error goes on. `pid` names the process that
    will publish it (a worker may stage a file its parent commits).
    """
    final = Path(final)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_path(final, pid)
    try:
        write(tmp)
        fault_point("staged")
        fsync_path(tmp)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def publish(tmp: Path, final: str | Path, replace: bool = True) -> Path:
    """Rename a staged file into place and fsync the folder, so the rename survives a power loss too.

    `replace=False` never overwrites: a finished file already there raises FileExistsError (the
    temporary file is left to the caller).
    """
    final = Path(final)
    if replace:
        os.replace(tmp, final)
    else:
        _rename_no_clobber(tmp, final)
    fault_point("renamed")
    fsync_path(final.parent)
    fault_point("published")
    return final


def atomic_write(final: str | Path, write: Callable[[Path], None], replace: bool = True) -> Path:
    """`stage` then `publish`: the whole new file or the old state, never a mix."""
    tmp = stage(final, write)
    try:
        return publish(tmp, final, replace)
    finally:
        tmp.unlink(missing_ok=True)


def write_bytes(final: str | Path, data: bytes) -> Path:
    return atomic_write(final, lambda tmp: tmp.write_bytes(data))


def write_text(final: str | Path, text: str) -> Path:
    return write_bytes(final, text.encode("utf-8"))


def _rename_no_clobber(tmp: Path, final: Path) -> None:
    """A hard link fails if `final` exists (atomically, unlike a check then a rename); then drop the temp."""
    try:
        os.link(tmp, final)
    except FileExistsError:
        raise
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV, errno.EMLINK):
            raise
        if final.exists():  # a file system without hard links: the check and the rename are two steps
            raise FileExistsError(errno.EEXIST, "exists", str(final)) from None
        os.rename(tmp, final)
        return
    os.unlink(tmp)


def fault_point(step: str) -> None:
    """Kill, fail or pause here when CLOTHCLI_FAULT names this step (for kill tests and the soak bench)."""
    spec = os.environ.get(FAULT_ENV)
    if not spec:
        return
    parts = spec.split(":")
    if parts[0] != step:
        return
    _fault_counts[step] = _fault_counts.get(step, 0) + 1
    nth = int(parts[2]) if len(parts) > 2 and parts[2] else 1
    if _fault_counts[step] != nth:
        return
    action = parts[1] if len(parts) > 1 else "kill"
    if action == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    elif action == "raise":
        raise InjectedFault(errno.EIO, f"injected fault at step {step!r}")
    elif action.startswith("pause="):
        print(f"clothcli-fault: paused at {step}", file=sys.stderr, flush=True)
        time.sleep(float(action.split("=", 1)[1]))
