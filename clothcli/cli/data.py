"""`clothcli data ...`: inspect, check, reindex and import the dataset."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import typer
from rich import box
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from clothcli.cli import data_import
from clothcli.cli.common import console, open_catalog
from clothcli.schema import load_schema
from clothcli.store.check import ERROR, WARNING, check_dataset, fix_dataset
from clothcli.store.info import GarmentSummary, dataset_summary
from clothcli.store.reindex import reindex, scan_recordings

data_app = typer.Typer(help="Inspect, check, reindex and import the dataset.", no_args_is_help=True)

_LEVEL_STYLE = {ERROR: "bold red", WARNING: "yellow", "info": "dim"}


@contextmanager
def _progress(what: str, total: int) -> Iterator[Callable[[], None]]:
    with Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                  transient=True) as bar:
        task = bar.add_task(what, total=total)
        yield lambda: bar.advance(task)


@data_app.command("info")
def info_cmd(ctx: typer.Context) -> None:
    """Per-garment counts: sessions, iterations, valid / invalid / unreviewed, labelled or not."""
    schema = load_schema()
    with open_catalog(ctx, create=False) as catalog:
        summary = dataset_summary(catalog, schema)
    table = Table(title=f"dataset {catalog.root}  (labels under schema {schema.content_hash})", title_justify="left",
                  show_footer=True, box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    columns = ("garment", "source", "sess", "iters", "valid", "invalid", "unrev", "usable", "labels")
    tot = summary.total()
    footers = ("total", str(len(summary.garments)), str(tot.sessions), str(tot.iterations), str(tot.valid),
               str(tot.invalid), str(tot.unreviewed), str(tot.usable), f"{tot.labelled} complete")
    for col, foot in zip(columns, footers, strict=True):
        table.add_column(col, footer=foot, justify="left" if col in ("source", "labels") else "right",
                         no_wrap=col != "labels", overflow="fold")
    for g in summary.garments:
        table.add_row(str(g.garment_id), g.source, str(g.sessions), str(g.iterations), str(g.valid),
                      str(g.invalid), str(g.unreviewed), str(g.usable), _labels_cell(g))
    console.print(table)
    console.print("[dim]valid / invalid: the latest review verdict (a person's, or an automatic verdict accepted "
                  "with review --accept-auto); unrev: not reviewed; usable: the review verdict, else the automatic "
                  "contact verdict; sess: sessions; iters: iterations[/]")


def _labels_cell(g: GarmentSummary) -> str:
    if g.label_state == "none":
        return "[red]none[/]"
    kinds = ", ".join(kind if len(g.label_kinds) == 1 else f"{kind} {n}" for kind, n in sorted(g.label_kinds.items()))
    n = g.labelled + g.missing_labels
    style = "green" if g.label_state == "complete" else "yellow"
    return f"[{style}]{g.labelled}/{n}[/] ({kinds})"


@data_app.command("check")
def check_cmd(
    ctx: typer.Context,
    fix: bool = typer.Option(False, "--fix", help="Remove stray temporary files of dead writers and index "
                             "orphaned files; never touches a finished file."),
    deep: bool = typer.Option(False, "--deep", help="Decode every GelSight frame (default: the first and last)."),
) -> None:
    """Verify every file against the catalog; exit 1 on anything missing, unreadable, orphaned or inconsistent.

    Stray `.partial` temporary files of interrupted writes are warnings (exit 0); --fix removes them.
    """
    schema = load_schema()
    with open_catalog(ctx, create=False) as catalog:
        finished, _ = scan_recordings(catalog.root)
        with _progress("checking", len(finished) + len(catalog.iterations())) as advance:
            report = check_dataset(catalog, schema, every_frame=deep, advance=advance)
        if report.findings:
            table = Table(title="data check", title_justify="left")
            for col in ("level", "kind", "where", "detail"):
                table.add_column(col, overflow="fold")
            for f in report.findings:
                table.add_row(f"[{_LEVEL_STYLE[f.level]}]{f.level}[/]", f.kind, escape(f.where), escape(f.detail))
            console.print(table)
        errors, warnings = report.count(ERROR), report.count(WARNING)
        console.print(f"{report.files} file(s), {report.rows} index row(s): {errors} error(s), {warnings} warning(s)")
        if fix:
            for line in fix_dataset(catalog, report) or ["nothing to fix"]:
                console.print(f"fix: {escape(line)}")
            report = check_dataset(catalog, schema, every_frame=deep)
            errors = report.count(ERROR)
            console.print(f"after --fix: {errors} error(s), {report.count(WARNING)} warning(s)")
    if errors:
        raise typer.Exit(1)


@data_app.command("reindex")
def reindex_cmd(ctx: typer.Context) -> None:
    """Rebuild the iteration index (and the garment and session rows it needs) from the files.

    Labels and review verdicts live only in the catalog and are kept.
    """
    with open_catalog(ctx) as catalog:
        finished, _ = scan_recordings(catalog.root)
        with _progress("reindexing", len(finished)) as advance:
            report = reindex(catalog, advance=advance)
    table = Table(title=f"reindex {catalog.root}", title_justify="left")
    table.add_column("")
    table.add_column("count", justify="right")
    for name, value in (("files", report.files), ("rows added", report.added), ("rows corrected", report.updated),
                        ("rows dropped (file gone)", report.removed), ("garments created", report.garments_created),
                        ("sessions created", report.sessions_created), ("unreadable files", len(report.unreadable)),
                        ("conflicting files", len(report.conflicts))):
        table.add_row(name, str(value))
    console.print(table)
    for rel, why in report.unreadable + report.conflicts:
        console.print(f"[red]not indexed[/] {escape(rel)}: {escape(why)}", highlight=False)
    if report.unreadable or report.conflicts:
        raise typer.Exit(1)


def register(app: typer.Typer) -> None:
    data_import.register(data_app)  # `data import-icra18` (clothcli/cli/data_import.py)
    app.add_typer(data_app, name="data")
