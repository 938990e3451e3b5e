"""`clothcli sim ...`: the simulated rig: whole datasets, garments, renders."""

from __future__ import annotations

import typer

from clothcli.cli.collect import dataset_command

sim_app = typer.Typer(help="The simulated rig: whole datasets, garments, renders.", no_args_is_help=True)


sim_app.command("dataset")(dataset_command)  # lives with `collect`: the same sessions, over many garments


def register(app: typer.Typer) -> None:
    app.add_typer(sim_app, name="sim")
