"""`clothcli sim ...`: the simulated rig: whole datasets, garments, renders."""

from __future__ import annotations

import typer

from clothcli.cli.common import not_yet

sim_app = typer.Typer(help="The simulated rig: whole datasets, garments, renders.", no_args_is_help=True)


@sim_app.command("dataset")
def dataset_cmd(ctx: typer.Context) -> None:
    """Collect a whole simulated dataset over many garments."""
    not_yet("sim dataset")


def register(app: typer.Typer) -> None:
    app.add_typer(sim_app, name="sim")
