"""`clothcli collect`: an autonomous collection session on a garment."""

from __future__ import annotations

import typer

from clothcli.cli.common import not_yet


def register(app: typer.Typer) -> None:
    @app.command("collect")
    def collect_cmd(ctx: typer.Context, garment: str = typer.Option(..., "--garment", help="Garment id.")) -> None:
        """Run an autonomous collection session on one garment (gripping iterations to HDF5)."""
        not_yet("collect")
