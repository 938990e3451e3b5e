"""`clothcli sim dataset`: a whole simulated dataset over many garments (the sessions of `collect`, in parallel).

Nothing starts without a size: a preset or explicit --garments and --iterations (the full preset writes tens of
gigabytes). The estimated disk and time are printed first, a store whose disk cannot hold them is refused
before anything is written, and on a terminal the user confirms (--yes skips the question).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from clothcli.cli.collect import InterruptedSession
from clothcli.cli.common import Command, Group, check_seed, console, data_root, open_catalog
from clothcli.errors import ClothError, DeviceError

sim_app = typer.Typer(cls=Group, no_args_is_help=True,
                      help="The simulated rig: whole simulated datasets (`sim dataset`), their review (`sim review`).")

MIN_TACTILE_SIZE = (32, 24)  # below this the renderer's marker dots and the contact check have nothing to work on


class UsageError(ClothError):
    exit_code = 2


def parse_tactile_size(text: str | None, sensor_size: tuple[int, int]) -> tuple[int, int] | None:
    """WxH within the sensor: at least MIN_TACTILE_SIZE, at most the rig's GelSight resolution."""
    if text is None:
        return None
    parts = text.lower().split("x")
    if len(parts) != 2 or not all(p.strip().isdigit() for p in parts):
        raise ClothError(f"--tactile-size must look like 320x240 (width x height in pixels), got {text!r}")
    width, height = int(parts[0]), int(parts[1])
    (min_w, min_h), (max_w, max_h) = MIN_TACTILE_SIZE, sensor_size
    if not (min_w <= width <= max_w and min_h <= height <= max_h):
        raise ClothError(f"--tactile-size {width}x{height}: the simulated GelSight renders from {min_w}x{min_h} up "
                         f"to its rig resolution {max_w}x{max_h}")
    return width, height


def _gb(n_bytes: float) -> str:
    return f"{n_bytes / 1e9:.1f} GB" if n_bytes >= 1e8 else f"{n_bytes / 1e6:.0f} MB"


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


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


def _presets_line() -> str:
    from clothcli.collect.dataset import PRESETS, iteration_bytes

    out = []
    for name, p in PRESETS.items():
        n = p.total_iterations or p.garments * p.iterations
        w, h = p.tactile_size or (640, 480)
        size = _gb(n * iteration_bytes((w, h)))
        out.append(f"{name} = {p.garments} garments, {n} iterations at {w}x{h}, about {size}")
    return "; ".join(out)


@sim_app.command("dataset", cls=Command)
def dataset_command(
    ctx: typer.Context,
    preset: str = typer.Option(None, "--preset", help="full: the paper's 153 garments, 6616 iterations at 640x480 "
                               "(tens of GB); small: 8 garments x 6 at 320x240. Required unless --garments and "
                               "--iterations are given."),
    garments: int = typer.Option(None, "--garments", help="Number of garments (ids 1..N) (with --preset: "
                                 "overrides the preset's)."),
    iterations: int = typer.Option(None, "--iterations", help="Iterations per garment (with --preset: overrides "
                                   "the preset's)."),
    seed: int = typer.Option(0, "--seed", help="Dataset seed, 0 <= s < 2^32: the garment generator's seed and "
                             "every session's."),
    jobs: int = typer.Option(None, "--jobs", "-j", help="Worker processes (default: all cores)."),
    tactile_size: str = typer.Option(None, "--tactile-size", help="GelSight resolution WxH, e.g. 320x240 "
                                     "(32x24 up to the rig's; default: the preset's, else the rig's)."),
    rig: Path = typer.Option(None, "--rig", help="A simulated rig file (default: hardware/sim.yaml)."),
    yes: bool = typer.Option(False, "--yes", "-y", help="Start without asking (a terminal asks after the "
                             "estimate)."),
) -> None:
    """Collect a whole simulated dataset over many garments, on all cores; re-run to complete it.

    Prints the estimated disk and time first and refuses when the free space is short (nothing written).
    """
    from clothcli.collect.dataset import PRESETS, dataset_jobs, estimate_dataset
    from clothcli.rig.config import load_rig
    from clothcli.store.catalog import store_writable

    if preset is None and (garments is None or iterations is None):
        raise UsageError("sim dataset needs a size: --preset full|small, or --garments N --iterations K "
                         f"({_presets_line()}); nothing was written")
    if preset is not None and preset not in PRESETS:
        raise UsageError(f"unknown preset {preset!r}; known: {', '.join(PRESETS)}")
    chosen = PRESETS[preset] if preset is not None else None
    if (garments is not None and garments <= 0) or (iterations is not None and iterations <= 0):
        raise ClothError("--garments and --iterations must be at least 1")
    if jobs is not None and jobs <= 0:
        raise ClothError(f"--jobs must be at least 1, got {jobs}")
    check_seed(seed)
    if rig is not None and not Path(rig).is_file():
        raise ClothError(f"--rig {rig}: no such rig file")
    config = load_rig(rig)
    if not config.is_simulated:
        raise ClothError(f"sim dataset needs a simulated rig; {rig} has real devices")
    tactile = config.devices["tactile"].params
    sensor_size = (int(tactile.get("width", 640)), int(tactile.get("height", 480)))
    size = parse_tactile_size(tactile_size, sensor_size) or (chosen.tactile_size if chosen else None)
    root = data_root(ctx)
    if not store_writable(root):
        open_catalog(ctx).close()  # the catalog's own one line: the store is read-only
    n_garments = garments or chosen.garments
    per_garment = iterations or chosen.iterations
    total = chosen.total_iterations if chosen and garments is None and iterations is None else None
    job_list = dataset_jobs(root, n_garments, per_garment, total, seed, str(Path(rig).resolve()) if rig else None,
                            size)
    n_workers = jobs or os.cpu_count() or 1
    estimate = estimate_dataset(root, job_list, size or sensor_size, n_workers)
    w, h = size or sensor_size
    console.print(f"{estimate.iterations} iterations to collect on {len(job_list)} garments at {w}x{h} into "
                  f"{root}: about {_gb(estimate.bytes)} and {_duration(estimate.seconds)} on {n_workers} "
                  f"worker(s); {_gb(estimate.free_bytes)} free", highlight=False, soft_wrap=True)
    if not estimate.fits:
        raise ClothError(f"not enough free space: about {_gb(estimate.bytes)} needed (with a 10 % margin), "
                         f"{_gb(estimate.free_bytes)} free on {estimate.where}; choose fewer --garments/--iterations, "
                         "a smaller --tactile-size or another --data; nothing was written")
    if not yes and estimate.iterations and sys.stdin.isatty() and console.is_terminal:
        if not typer.confirm("start?", default=False):
            console.print("nothing was written")
            raise typer.Exit(1)
    open_catalog(ctx).close()  # create the catalog once, before the workers race to
    _run(job_list, n_workers)


def _run(job_list: list, n_workers: int) -> None:
    from clothcli.collect.dataset import run_dataset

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
            outcomes = run_dataset(job_list, n_workers, on_iteration, on_garment)
        except KeyboardInterrupt:
            raise InterruptedSession("dataset interrupted; every finished iteration is stored: run the same "
                                     "command again to complete it") from None
    console.print(dataset_table(outcomes, time.monotonic() - started))
    failed = [o for o in outcomes if o.status == "aborted"]
    if failed:
        raise DeviceError(f"{len(failed)} garment session(s) aborted on device faults (e.g. garment "
                          f"{failed[0].garment_id}: {failed[0].message}); run the command again to retry them")


@sim_app.command("review", cls=Command)
def review_command(
    ctx: typer.Context,
    seed: int = typer.Option(0, "--seed", help="Seeds the reviewer's errors (one draw per recording)."),
    miss_rate: float = typer.Option(None, "--miss-rate", help="Share of poor grips passed as valid "
                                    "(default: clothcli.sim.reviewer.MISS_RATE, 0.10)."),
    false_alarm_rate: float = typer.Option(None, "--false-alarm-rate", help="Share of good grips marked invalid "
                                           "(default: clothcli.sim.reviewer.FALSE_ALARM_RATE, 0.04)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print what it would decide; record nothing."),
) -> None:
    """The paper's reviewer, simulated: mark the poor grips of collected sessions invalid.

    Reviews every unreviewed iteration of the store's collect sessions as a person looking at the frames
    would (poor contact: invalid; no contact: invalid; good contact: valid), with a person's miss and
    false-alarm rates. Verdicts are recorded with source 'sim', author 'sim-reviewer'; a person's review is
    never overridden. Train after it: tactile networks then learn from good grips only, the depth network
    learns poor grips as failures (Sec. IV-C).
    """
    from clothcli.sim import reviewer

    check_seed(seed)
    miss = reviewer.MISS_RATE if miss_rate is None else miss_rate
    false_alarm = reviewer.FALSE_ALARM_RATE if false_alarm_rate is None else false_alarm_rate
    with open_catalog(ctx, create=False) as catalog:
        rows = catalog.iterations(kinds=("collect",))
        if not rows:
            raise ClothError(f"no collected iterations in {data_root(ctx)}; run `clothcli sim dataset` first")
        act = reviewer.plan_reviews if dry_run else reviewer.review_store
        tally = act(catalog, rows, seed, miss, false_alarm)
    title = ("simulated review (dry run: nothing recorded)" if dry_run else
             f"simulated review: {len(tally.verdicts)} verdicts recorded (source sim, author {reviewer.AUTHOR})")
    table = Table("grip (simulator's truth) → verdict", "iterations", title=title)
    for key in sorted(tally.counts):
        table.add_row(key, str(tally.counts[key]))
    console.print(table)


def register(app: typer.Typer) -> None:
    app.add_typer(sim_app, name="sim")
