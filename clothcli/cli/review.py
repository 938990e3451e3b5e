"""`clothcli review` and `clothcli show`: mark iterations valid / invalid, inspect one iteration."""

from __future__ import annotations

import typer

from clothcli.cli.common import not_yet


def register(app: typer.Typer) -> None:
    @app.command("review")
    def review_cmd(ctx: typer.Context) -> None:
        """Mark gripping iterations valid or invalid, one at a time."""
        not_yet("review")

    @app.command("show")
    def show_cmd(ctx: typer.Context, iteration: str = typer.Argument(...)) -> None:
        """Show one iteration's contact sheet and attributes."""
        not_yet("show")
