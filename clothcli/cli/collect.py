"""`clothcli collect`: an autonomous collection session on one garment, with a live view and a summary."""

from __future__ import annotations

import signal
import time
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from clothcli.cli.common import Command, check_seed, console, err_console, open_catalog, parse_garment_id
from clothcli.collect.options import DEFAULT_ITERATIONS
from clothcli.errors import ClothError, DeviceError

if TYPE_CHECKING:
    from clothcli.collect.session import SessionResult, StopRequest


class InterruptedSession(ClothError):
    """The session was stopped by Ctrl-C; everything finished is stored and it can be resumed."""

    exit_code = 130


@contextmanager
def ctrl_c_finishes_iteration(stop: StopRequest):
    """First Ctrl-C: finish the iteration in flight, then stop. Second: abandon it (no partial file stays)."""

    def handler(signum: int, frame: Any) -> None:
        if stop.requested:
            if stop.in_flight:  # between iterations there is nothing to abandon: the session is stopping
                raise KeyboardInterrupt
            return
        stop.request()
        err_console.print("[yellow]stopping after the iteration in flight (Ctrl-C again abandons it)[/]")

    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class LiveView:
    """Iteration i of N, contact rate so far, frames recorded, elapsed and remaining time."""

    def __init__(self) -> None:
        self.progress = Progress(
            TextColumn("iteration {task.completed:.0f} of {task.total:.0f}"), BarColumn(bar_width=20),
            TextColumn("contact {task.fields[rate]}"), TextColumn("frames {task.fields[frames]}"),
            TextColumn("faults {task.fields[faults]}"), TimeElapsedColumn(), TimeRemainingColumn(),
            console=console, transient=False,
        )
        self.task: Any = None

    def __call__(self, kind: str, payload: dict[str, Any]) -> None:
        if kind == "start":
            plan, counts = payload["plan"], payload["counts"]
            self.task = self.progress.add_task(
                plan.session_id, total=plan.planned_iterations,
                completed=payload["start_index"], **self._fields(counts))
        elif kind == "iteration" and self.task is not None:
            self.progress.update(self.task, completed=payload["index"] + 1, **self._fields(payload["counts"]))

    @staticmethod
    def _fields(counts: Any) -> dict[str, Any]:
        rate = f"{counts.contact}/{counts.done} ({counts.contact_rate:.0%})" if counts.done else "-"
        return {"rate": rate, "frames": counts.frames, "faults": counts.faults}


def summary_table(result: SessionResult, wall_s: float) -> Table:
    c = result.counts
    table = Table(title=f"session {result.plan.session_id}", show_header=False)
    table.add_column("what")
    table.add_column("value", justify="right")
    rows = [
        ("garment", str(result.plan.garment_id)), ("status", result.status),
        ("iterations", f"{c.done} of {result.plan.planned_iterations}"),
        ("contact", f"{c.contact} ({c.contact_rate:.1%})"), ("no contact", str(c.no_contact)),
        ("slipped (contact, not held)", str(c.slipped)), ("faults", str(c.faults)),
        ("frames recorded", str(c.frames)), ("sensor", result.sensor_id), ("seed", str(result.plan.seed)),
        ("this run", f"{c.done - result.start_index} iterations in {wall_s:.1f} s"),
    ]
    for what, value in rows:
        table.add_row(what, value)
    return table


def register(app: typer.Typer) -> None:
    @app.command("collect", cls=Command)
    def collect_cmd(
        ctx: typer.Context,
        garment: str = typer.Option(..., "--garment", help="Garment id (an integer)."),
        iterations: int = typer.Option(None, "--iterations", "-n",
                                       help=f"Gripping iterations in the session (default: {DEFAULT_ITERATIONS})."),
        rig: Path = typer.Option(None, "--rig", help="Rig file (default: hardware/sim.yaml, the simulated rig)."),
        seed: int = typer.Option(None, "--seed", help="Session seed (default: random, stored for --resume)."),
        resume: str = typer.Option(None, "--resume", help="Continue this session (same seed, rig and sensor)."),
        policy: str = typer.Option("random", "--policy", help="Grip choice: random (the paper's) or strongest."),
    ) -> None:
        """Run an autonomous collection session on one garment: every gripping iteration to HDF5."""
        from clothcli.collect.session import StopRequest, collect, new_plan, resume_plan

        garment_id = parse_garment_id(garment)
        check_seed(seed)
        catalog = open_catalog(ctx)
        try:
            if resume:
                if seed is not None or rig is not None:
                    raise ClothError("--resume continues with the session's own seed and rig; drop --seed/--rig")
                plan = resume_plan(catalog, resume, garment_id, iterations)
            else:
                plan = new_plan(garment_id, DEFAULT_ITERATIONS if iterations is None else iterations, rig, seed, policy)
            stop, view = StopRequest(), LiveView()
            started = time.monotonic()
            with ctrl_c_finishes_iteration(stop):  # held until the resume hint is out
                with view.progress:
                    result = collect(catalog, plan, resume=bool(resume), stop=stop, on_event=view)
                console.print(summary_table(result, time.monotonic() - started))
                if result.status == "interrupted":
                    lost = (f"iteration {result.abandoned_iteration} was abandoned (no file); "
                            if result.abandoned_iteration is not None else "")
                    err_console.print(f"[yellow]session interrupted;[/] {lost}resume with: {result.resume_command}",
                                      highlight=False, soft_wrap=True)
                    raise typer.Exit(InterruptedSession.exit_code)
        finally:
            catalog.close()
        if result.status == "aborted":
            raise DeviceError(f"session aborted: {result.message}; resume with: {result.resume_command}")
