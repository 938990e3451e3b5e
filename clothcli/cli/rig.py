"""`clothcli rig ...` and `clothcli calibrate`: check real devices, record a GelSight background."""

from __future__ import annotations

import typer

from clothcli.cli.common import not_yet

rig_app = typer.Typer(help="Check the devices of a rig file.", no_args_is_help=True)


@rig_app.command("check")
def check_cmd(ctx: typer.Context) -> None:
    """Connect to every device of a rig and report what works."""
    not_yet("rig check")


def register(app: typer.Typer) -> None:
    app.add_typer(rig_app, name="rig")
