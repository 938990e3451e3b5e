"""`clothcli explore`: closed-loop exploration with re-trials."""

from __future__ import annotations

import typer

from clothcli.cli.common import not_yet


def register(app: typer.Typer) -> None:
    @app.command("explore")
    def explore_cmd(ctx: typer.Context) -> None:
        """Explore a garment closed-loop: the depth network picks, the tactile network predicts and re-tries."""
        not_yet("explore")
