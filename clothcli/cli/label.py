"""`clothcli label`: the 11-property labels of a garment."""

from __future__ import annotations

import typer

from clothcli.cli.common import not_yet


def register(app: typer.Typer) -> None:
    @app.command("label")
    def label_cmd(ctx: typer.Context) -> None:
        """Label a garment's properties (schema: schemas/properties.yaml)."""
        not_yet("label")
