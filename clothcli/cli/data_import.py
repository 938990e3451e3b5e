"""`clothcli data import-icra18 PATH`: bring the paper's public dataset into the store (thin: parse, run, render)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from clothcli.cli.common import console, data_root
from clothcli.schema import load_schema
from clothcli.store.catalog import Catalog

if TYPE_CHECKING:
    from clothcli.importers.icra18 import ImportReport


def _summary(report: ImportReport, root: Path) -> Table:
    table = Table(title=f"ICRA18 import into {root}")
    table.add_column("what")
    table.add_column("count", justify="right")
    for what, n in (("trials listed", report.trials_listed), ("imported now", report.imported),
                    ("already imported", report.already_imported), ("not imported", report.not_imported),
                    ("garments created", report.garments_created), ("garments labelled", report.labels_written)):
        table.add_row(what, str(n))
    return table


def _problems(report: ImportReport) -> Table:
    table = Table(title=f"{len(report.problems)} problem(s): reported and skipped")
    table.add_column("where")
    table.add_column("reason", overflow="fold")
    for p in report.problems:
        table.add_row(p.where, p.reason)
    return table


def register(data_app: typer.Typer) -> None:
    @data_app.command("import-icra18")
    def import_icra18_cmd(
        ctx: typer.Context,
        path: Path = typer.Argument(..., help="Data_ICRA18.tar (uncompressed) or the folder it extracts to."),
        data: Path | None = typer.Option(None, "--data", help="Dataset root to import into (default: global --data)."),
        jobs: int = typer.Option(1, "--jobs", "-j", min=1, help="Worker processes converting trials."),
        garment_offset: int = typer.Option(
            0, "--garment-offset", min=0, help="Garment id = offset + cloth index (to sit beside other garments)."),
    ) -> None:
        """Import the ICRA 2018 dataset: one iteration per trial, imported labels, the train/test split.

        Resumable and idempotent: trials already in the store are skipped. A missing or corrupt trial is
        listed at the end and skipped.
        """
        root = data if data is not None else data_root(ctx)
        from clothcli.importers.icra18 import Icra18Importer

        with Catalog.open(root) as catalog:
            importer = Icra18Importer(catalog, load_schema(), garment_offset=garment_offset)
            with Progress(TextColumn("[bold]importing"), BarColumn(), MofNCompleteColumn(),
                          TextColumn("{task.description}"), TimeRemainingColumn(), console=console) as bar:
                task = bar.add_task("", total=None)
                report = importer.run(
                    path, jobs=jobs,
                    on_total=lambda n: bar.update(task, total=n),
                    on_trial=lambda where: bar.update(task, advance=1, description=where),
                )
        console.print(_summary(report, root))
        if report.problems:
            console.print(_problems(report))
