"""`clothcli train`, `clothcli eval`, `clothcli infer`: the paper's tactile and depth networks."""

from __future__ import annotations

import typer

from clothcli.cli.common import not_yet


def register(app: typer.Typer) -> None:
    @app.command("train")
    def train_cmd(ctx: typer.Context, network: str = typer.Argument(..., help="tactile | video | depth")) -> None:
        """Train a network on the store."""
        not_yet("train")

    @app.command("eval")
    def eval_cmd(ctx: typer.Context, model: str = typer.Argument(...)) -> None:
        """Evaluate a trained network: per-property accuracy on seen and unseen garments."""
        not_yet("eval")

    @app.command("infer")
    def infer_cmd(ctx: typer.Context, recording: list[str] = typer.Argument(...)) -> None:
        """Predict the properties of a recording."""
        not_yet("infer")
