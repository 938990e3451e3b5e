"""Child processes that end with their command, whatever ends it.

A command stops the same way on SIGINT (Ctrl-C), SIGTERM (`kill`, `timeout`, a batch system) and SIGHUP (the
terminal went away): SIGTERM and SIGHUP are handed to whatever SIGINT does at that moment, so a collection
finishes its iteration in flight and a training or an import unwinds through its `finally` blocks, ending
its worker processes. Workers ignore those signals themselves (a signal to the whole process group must not
kill them mid-write: the parent decides) and are killed by the kernel if the parent dies without that
chance (SIGKILL), so none is left running, re-parented to init.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

STOP_SIGNALS = (signal.SIGTERM, signal.SIGHUP)  # handled as SIGINT is
_PR_SET_PDEATHSIG = 1  # linux/prctl.h


@contextmanager
def stop_signals_as_interrupt(received: list[int]) -> Iterator[None]:
    """While inside: SIGTERM and SIGHUP do what SIGINT does now; each signal number is appended to `received`."""
    if threading.current_thread() is not threading.main_thread():  # only the main thread may set handlers
        yield
        return

    def forward(signum: int, frame: object) -> None:
        received.append(signum)
        handler = signal.getsignal(signal.SIGINT)
        if callable(handler):
            handler(signal.SIGINT, frame)
        else:  # SIG_DFL, or SIG_IGN as a shell leaves it for a background job: SIGTERM still stops
            raise KeyboardInterrupt

    active, lock, main_id = [True], threading.Lock(), threading.main_thread().ident

    def redeliver(unraisable) -> None:  # noqa: ANN001 - sys.UnraisableHookArgs
        """An interrupt raised where Python ignores exceptions (an at-fork hook, e.g. while a DataLoader forks
        its workers) would be lost: the command would run on. Send the signal again a moment later, from
        another thread to the main thread (so a sleep or a wait there is interrupted), to be handled outside
        this hook; only while the handlers above are installed (under the lock that ends that time)."""
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            sig = received[-1] if received else signal.SIGINT

            def again() -> None:
                with lock:
                    if active[0]:
                        signal.pthread_kill(main_id, sig)

            threading.Timer(0.1, again).start()
            return
        previous_hook(unraisable)

    previous = {sig: signal.signal(sig, forward) for sig in STOP_SIGNALS}
    previous_hook, sys.unraisablehook = sys.unraisablehook, redeliver
    try:
        yield
    finally:
        with lock:
            active[0] = False
        sys.unraisablehook = previous_hook
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def start_worker(parent_pid: int) -> None:
    """Initializer of a worker process: leave stopping to the parent, and die with it."""
    for sig in (signal.SIGINT, *STOP_SIGNALS):
        signal.signal(sig, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: the parent's own shutdown still ends the worker
            pass
    if os.getppid() != parent_pid:  # the parent died before the death signal was armed
        os._exit(1)


def kill_processes(processes: Iterable[multiprocessing.process.BaseProcess] | None = None,
                   timeout_s: float = 10.0) -> None:
    """Abandon worker processes now (a second Ctrl-C): SIGKILL and reap them. Their writes are atomic, so
    nothing partial is left under a final name. Default: every multiprocessing child of this process."""
    procs = [p for p in (multiprocessing.active_children() if processes is None else processes) if p.is_alive()]
    for p in procs:
        p.kill()
    for p in procs:
        p.join(timeout_s)
