"""`clothcli data ...`: inspect, check, reindex and import the dataset."""

from __future__ import annotations

import typer

from clothcli.cli.common import not_yet

data_app = typer.Typer(help="Inspect, check, reindex and import the dataset.", no_args_is_help=True)


@data_app.command("info")
def info_cmd(ctx: typer.Context) -> None:
    """Per-garment counts: sessions, iterations, valid / invalid / unreviewed, labelled or not."""
    not_yet("data info")


def register(app: typer.Typer) -> None:
    app.add_typer(data_app, name="data")
