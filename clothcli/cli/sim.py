"""`clothcli sim ...`: the simulated rig: whole datasets, garments, renders."""

from __future__ import annotations

import typer

from clothcli.cli.collect import dataset_command
from clothcli.cli.common import console, data_root, open_catalog
from clothcli.errors import ClothError

sim_app = typer.Typer(help="The simulated rig: whole datasets, garments, renders.", no_args_is_help=True)


sim_app.command("dataset")(dataset_command)  # lives with `collect`: the same sessions, over many garments


@sim_app.command("review")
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
    from rich.table import Table

    from clothcli.sim import reviewer

    if not 0 <= seed < 2**32:
        raise ClothError(f"--seed must be between 0 and 2**32 - 1, got {seed}")
    miss = reviewer.MISS_RATE if miss_rate is None else miss_rate
    false_alarm = reviewer.FALSE_ALARM_RATE if false_alarm_rate is None else false_alarm_rate
    with open_catalog(ctx, create=False) as catalog:
        kinds = {s["session_id"]: s["kind"] for s in catalog.sessions()}
        rows = [r for r in catalog.iterations() if kinds.get(r.session_id) == "collect"]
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
