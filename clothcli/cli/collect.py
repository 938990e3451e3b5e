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

from clothcli.cli.common import console, data_root, err_console, open_catalog, parse_garment_id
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
    @app.command("collect")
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


def _parse_size(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() and int(p) > 0 for p in parts):
        raise ClothError(f"--tactile-size must look like 320x240 (width x height in pixels), got {text!r}")
    return int(parts[0]), int(parts[1])


def dataset_table(outcomes: list[Any], wall_s: float) -> Table:
    table = Table(title="simulated dataset")
    for name in ("garments", "iterations", "contact", "contact rate", "faults", "frames", "unfinished", "time"):
        table.add_column(name, justify="right")
    done = sum(o.done for o in outcomes)
    contact = sum(o.contact for o in outcomes)
    unfinished = sum(o.status not in ("finished", "skipped") for o in outcomes)
    table.add_row(str(len(outcomes)), str(done), str(contact), f"{contact / done:.1%}" if done else "-",
                  str(sum(o.faults for o in outcomes)), str(sum(o.frames for o in outcomes)), str(unfinished),
                  f"{wall_s:.0f} s")
    return table


def dataset_command(
    ctx: typer.Context,
    preset: str = typer.Option("full", "--preset", help="full: the paper's 153 garments, 6616 iterations; small."),
    garments: int = typer.Option(None, "--garments", help="Number of garments (ids 1..N) (default: the preset's)."),
    iterations: int = typer.Option(None, "--iterations", help="Iterations per garment (default: the preset's)."),
    seed: int = typer.Option(0, "--seed", help="Dataset seed: the garment generator's seed and every session's."),
    jobs: int = typer.Option(None, "--jobs", "-j", help="Worker processes (default: all cores)."),
    tactile_size: str = typer.Option(None, "--tactile-size", help="GelSight resolution WxH, e.g. 320x240."),
    rig: Path = typer.Option(None, "--rig", help="A simulated rig file (default: hardware/sim.yaml)."),
) -> None:
    """Collect a whole simulated dataset over many garments, on all cores; re-run to complete it."""
    import os

    from clothcli.collect.dataset import PRESETS, dataset_jobs, run_dataset
    from clothcli.rig.config import load_rig

    if preset not in PRESETS:
        raise ClothError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    chosen = PRESETS[preset]
    if (garments is not None and garments <= 0) or (iterations is not None and iterations <= 0):
        raise ClothError("--garments and --iterations must be at least 1")
    if jobs is not None and jobs <= 0:
        raise ClothError(f"--jobs must be at least 1, got {jobs}")
    if not load_rig(rig).is_simulated:
        raise ClothError(f"sim dataset needs a simulated rig; {rig} has real devices")
    size = _parse_size(tactile_size) or chosen.tactile_size
    total = chosen.total_iterations if garments is None and iterations is None else None
    job_list = dataset_jobs(data_root(ctx), garments or chosen.garments, iterations or chosen.iterations, total,
                            seed, str(Path(rig).resolve()) if rig else None, size)
    open_catalog(ctx).close()  # create the catalog once, before the workers race to
    planned = sum(j.iterations for j in job_list)
    started = time.monotonic()
    progress = Progress(TextColumn("[bold]dataset"), BarColumn(), TextColumn("{task.completed:.0f}/{task.total:.0f}"),
                        TextColumn("contact {task.fields[rate]}"), TextColumn("garments {task.fields[garments]}"),
                        TimeElapsedColumn(), TimeRemainingColumn(), console=console)
    tally = {"done": 0, "contact": 0, "garments": 0}
    with progress:
        task = progress.add_task("dataset", total=planned, rate="-", garments=f"0/{len(job_list)}")

        def count(iterations: int, contacts: int) -> None:
            tally["done"] += iterations
            tally["contact"] += contacts
            progress.update(task, advance=iterations, rate=f"{tally['contact'] / max(tally['done'], 1):.1%}")

        def on_iteration(gid: int, iterations: int, contacts: int) -> None:
            count(iterations, contacts)

        def on_garment(outcome: Any) -> None:
            tally["garments"] += 1
            if outcome.status == "skipped":  # complete before this run: its iterations count as done
                count(outcome.done, outcome.contact)
            progress.update(task, garments=f"{tally['garments']}/{len(job_list)}")

        try:
            outcomes = run_dataset(job_list, jobs or os.cpu_count() or 1, on_iteration, on_garment)
        except KeyboardInterrupt:
            raise InterruptedSession("dataset interrupted; every finished iteration is stored: run the same "
                                     "command again to complete it") from None
    console.print(dataset_table(outcomes, time.monotonic() - started))
    failed = [o for o in outcomes if o.status == "aborted"]
    if failed:
        raise DeviceError(f"{len(failed)} garment session(s) aborted on device faults (e.g. garment "
                          f"{failed[0].garment_id}: {failed[0].message}); run the command again to retry them")
