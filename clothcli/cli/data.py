"""`clothcli data ...`: inspect, check, reindex and import the dataset."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import typer
from rich import box
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from clothcli.cli import data_import
from clothcli.cli.common import Command, Group, console, data_root, open_catalog, parse_garment_id
from clothcli.errors import CatalogError, ClothError
from clothcli.schema import load_schema
from clothcli.store.catalog import SESSION_KINDS
from clothcli.store.info import GarmentSummary, dataset_summary

# the recording readers (h5py, numpy) load only in the commands that open recordings: `data info` starts fast

data_app = typer.Typer(cls=Group, help="Inspect, check, reindex and import the dataset.", no_args_is_help=True)

_LEVEL_STYLE = {"error": "bold red", "warning": "yellow", "info": "dim"}
_OLD_FORMAT_ROWS = 10  # files of an older recording format listed one by one


@contextmanager
def _progress(what: str, total: int) -> Iterator[Callable[[], None]]:
    with Progress(TextColumn(what), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(), console=console,
                  transient=True) as bar:
        task = bar.add_task(what, total=total)
        yield lambda: bar.advance(task)


KIND_LETTER = {"collect": "c", "import": "i", "explore": "e"}  # as in session ids: g0042-c-..., g0012-i-icra18


@data_app.command("info", cls=Command)
def info_cmd(ctx: typer.Context) -> None:
    """Per-garment counts: sessions by kind, iterations, valid / invalid / unreviewed, labelled or not."""
    schema = load_schema()
    with open_catalog(ctx, create=False, readonly=None) as catalog:
        summary = dataset_summary(catalog, schema)
    table = Table(title=f"dataset {catalog.root}  (labels under schema {schema.content_hash})", title_justify="left",
                  show_footer=True, box=box.SIMPLE_HEAD, pad_edge=False, collapse_padding=True)
    columns = ("garment", "source", "sess", "iters", "valid", "invalid", "unrev", "usable", "explore", "labels")
    tot = summary.total()
    kinds: dict[str, int] = {}
    for g in summary.garments:
        for kind, n in g.session_kinds.items():
            kinds[kind] = kinds.get(kind, 0) + n
    footers = ("total", str(len(summary.garments)), _kinds_cell(tot.sessions, kinds), str(tot.iterations),
               str(tot.valid), str(tot.invalid), str(tot.unreviewed), str(tot.usable), str(tot.explore_trials),
               f"{tot.labelled} complete")
    for col, foot in zip(columns, footers, strict=True):
        table.add_column(col, footer=foot, justify="left" if col in ("source", "sess", "labels") else "right",
                         no_wrap=col != "labels", overflow="fold")
    for g in summary.garments:
        table.add_row(str(g.garment_id), g.source, _kinds_cell(g.sessions, g.session_kinds), str(g.iterations),
                      str(g.valid), str(g.invalid), str(g.unreviewed), str(g.usable), str(g.explore_trials),
                      _labels_cell(g))
    console.print(table)
    console.print("[dim]sess: sessions by kind (c collect, i import, e explore); iters: iterations; valid / invalid: "
                  "the latest review verdict (a person's, or an automatic verdict accepted with review "
                  "--accept-auto); unrev: not reviewed; usable: collect/import iterations valid by the review "
                  "verdict, else the automatic contact verdict (what train uses); explore: the robot's explore "
                  "trials (used only with --include explore). `clothcli data sessions` lists the sessions.[/]")


def _kinds_cell(n: int, kinds: dict[str, int]) -> str:
    parts = " ".join(f"{KIND_LETTER.get(k, k)}{v}" for k, v in sorted(kinds.items(), key=lambda kv: kv[0]))
    return f"{n} ({parts})" if parts else str(n)


@data_app.command("sessions", cls=Command)
def sessions_cmd(
    ctx: typer.Context,
    garment: str = typer.Option(None, "--garment", help="Only this garment's sessions."),
    kind: str = typer.Option(None, "--kind", help=f"Only sessions of this kind: {' | '.join(SESSION_KINDS)}."),
) -> None:
    """List the sessions (oldest first) with their kind, status and counts; ids for `review --session`,
    `collect --resume` and `data iterations`."""
    garment_id = parse_garment_id(garment) if garment is not None else None
    if kind is not None and kind not in SESSION_KINDS:
        raise ClothError(f"--kind {kind!r}: choose one of {', '.join(SESSION_KINDS)}")
    with open_catalog(ctx, create=False, readonly=None) as catalog:
        rows = catalog.session_summaries(garment_id, kind)
    table = Table(title=f"sessions in {catalog.root}", title_justify="left", box=box.SIMPLE_HEAD)
    session_width = max((len(r["session_id"]) for r in rows), default=7)
    for col in ("session", "garment", "kind", "status", "iters", "contact", "valid", "invalid", "unrev", "faults",
                "started"):  # the ids are what a user copies: never cut, whatever the terminal's width
        table.add_column(col, justify="left" if col in ("session", "kind", "status", "started") else "right",
                         no_wrap=col == "session", min_width=session_width if col == "session" else None,
                         overflow="fold")
    for r in rows:
        iters = f"{r['iterations']}/{r['planned_iterations']}" if r["planned_iterations"] else str(r["iterations"])
        table.add_row(r["session_id"], str(r["garment_id"]), r["kind"], r["status"], iters, str(r["contact"]),
                      str(r["valid"]), str(r["invalid"]), str(r["unreviewed"]), str(r["faults"]),
                      (r["started_at"] or "")[:19].replace("T", " "))
    console.print(table)
    console.print(f"{len(rows)} session(s); `clothcli data iterations SESSION` lists one session's iterations",
                  highlight=False)


@data_app.command("iterations", cls=Command)
def iterations_cmd(
    ctx: typer.Context,
    session: str = typer.Argument(..., metavar="SESSION", help="A session id (see `clothcli data sessions`)."),
) -> None:
    """List one session's iterations: the ids that `show`, `review --set` and `infer` take."""
    with open_catalog(ctx, create=False, readonly=None) as catalog:
        if catalog.session(session) is None:
            raise CatalogError(f"no session {session!r} in the catalog at {catalog.root} "
                               "(`clothcli data sessions` lists them)")
        rows = catalog.iterations(session_id=session)
    table = Table(title=f"session {session}", title_justify="left", box=box.SIMPLE_HEAD)
    widths = {"id": max((len(str(r.id)) for r in rows), default=2), "ref": max((len(r.ref) for r in rows), default=3)}
    for col in ("id", "ref", "outcome", "contact", "score", "frames", "review", "usable", "file"):
        table.add_column(col, justify="right" if col in ("id", "score", "frames") else "left", no_wrap=col in widths,
                         min_width=widths.get(col), overflow="fold")  # ids never cut, whatever the width
    for r in rows:
        table.add_row(str(r.id), r.ref, r.outcome, "yes" if r.contact else "no", f"{r.contact_score:.3f}",
                      str(r.n_frames), r.review_state if r.review_source != "auto" else f"{r.review_state} (auto)",
                      "yes" if r.effective_valid else "no", escape(r.path))
    console.print(table)
    console.print(f"{len(rows)} iteration(s); e.g. `clothcli show {rows[0].id if rows else 'ID'}`", highlight=False)


def _labels_cell(g: GarmentSummary) -> str:
    if g.label_state == "none":
        return "[red]none[/]"
    kinds = ", ".join(kind if len(g.label_kinds) == 1 else f"{kind} {n}" for kind, n in sorted(g.label_kinds.items()))
    n = g.labelled + g.missing_labels
    style = "green" if g.label_state == "complete" else "yellow"
    return f"[{style}]{g.labelled}/{n}[/] ({kinds})"


@data_app.command("check", cls=Command)
def check_cmd(
    ctx: typer.Context,
    fix: bool = typer.Option(False, "--fix", help="Remove stray temporary files of dead writers and index "
                             "orphaned files; never touches a finished file."),
    deep: bool = typer.Option(False, "--deep", help="Decode every GelSight frame (default: the first and last)."),
) -> None:
    """Verify every file against the catalog; exit 1 on anything missing, unreadable, orphaned or inconsistent.

    Stray `.partial` temporary files of interrupted writes are warnings (exit 0); --fix removes them.
    """
    from clothcli.store.check import ERROR, WARNING, check_dataset, fix_dataset
    from clothcli.store.reindex import scan_recordings

    schema = load_schema()
    with open_catalog(ctx, create=False, readonly=None if not fix else False) as catalog:
        finished, _ = scan_recordings(catalog.root)
        with _progress("checking", len(finished) + len(catalog.iterations())) as advance:
            report = check_dataset(catalog, schema, every_frame=deep, advance=advance)
        if report.findings:
            table = Table(title="data check", title_justify="left")
            for col in ("level", "kind", "where", "detail"):
                table.add_column(col, overflow="fold")
            old = [f for f in report.findings if f.kind == "old_format"]
            for f in [f for f in report.findings if f.kind != "old_format"] + old[:_OLD_FORMAT_ROWS]:
                table.add_row(f"[{_LEVEL_STYLE[f.level]}]{f.level}[/]", f.kind, escape(f.where), escape(f.detail))
            if len(old) > _OLD_FORMAT_ROWS:  # a whole older dataset would be thousands of rows
                table.add_row("[dim]info[/]", "old_format", f"... and {len(old) - _OLD_FORMAT_ROWS} more file(s)",
                              "the same: see the count per format version below")
            console.print(table)
        errors, warnings = report.count(ERROR), report.count(WARNING)
        console.print(f"{report.files} file(s), {report.rows} index row(s): {errors} error(s), {warnings} warning(s)")
        if report.format_versions:
            console.print("recording format: " + ", ".join(
                f"version {v}: {n} file(s)" for v, n in sorted(report.format_versions.items(), reverse=True)))
        if fix:
            for line in fix_dataset(catalog, report) or ["nothing to fix"]:
                console.print(f"fix: {escape(line)}")
            report = check_dataset(catalog, schema, every_frame=deep)
            errors = report.count(ERROR)
            console.print(f"after --fix: {errors} error(s), {report.count(WARNING)} warning(s)")
    if errors:
        raise typer.Exit(1)


@data_app.command("reindex", cls=Command)
def reindex_cmd(ctx: typer.Context) -> None:
    """Rebuild the iteration index (and the garment and session rows it needs) from the files.

    Labels and review verdicts live only in the catalog and are kept.
    """
    from clothcli.store.reindex import reindex, scan_recordings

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


@data_app.command("cache", cls=Command)
def cache_cmd(
    ctx: typer.Context,
    network: str = typer.Option("tactile", "--network", help="tactile | video | depth | all"),
    arch: str = typer.Option("compact", "--arch", help="The architecture whose input size is cached (compact "
                             "64x80, vgg16/vgg19 224x224)."),
    model: Path | None = typer.Option(None, "--model", help="Cache for this model's network, input size and "
                                      "markers instead."),
    markers: str = typer.Option("remove", "--markers", help="remove | keep: the tactile frames as `train "
                                "--markers` reads them (default: as a new model does)."),
    check: bool = typer.Option(False, "--check", help="Only report what is cached; exit 1 when anything is missing, "
                               "stale or unreadable."),
    workers: int = typer.Option(2, "--workers", help="Processes that decode the recordings."),
) -> None:
    """Build (or check) the decoded training cache that `train` and `eval` read: DATA/cache/, ~0.3 MB per
    recording at 224x224 for the image network. Only recordings new or changed since are decoded."""
    from clothcli.learn.cache import CacheSpec, FrameCache, cache_root
    from clothcli.learn.datasets import collect_samples
    from clothcli.learn.models import arch_spec
    from clothcli.learn.train import labelled, report_unreadable

    jobs = _cache_jobs(network, arch, model, markers)
    schema = load_schema()
    root = data_root(ctx)
    with open_catalog(ctx, create=False, readonly=None) as catalog:
        wanted = {net: [s.path for s in labelled(collect_samples(catalog, schema, net))] for net, _, _ in jobs}
    table = Table(title=f"decoded cache of {root} (in {cache_root(root)})", title_justify="left")
    table.add_column("cache", no_wrap=True)
    for col in ("recordings", "added now", "judged now", "unreadable", "size", "per recording"):
        table.add_column(col, justify="right")
    incomplete = False
    for net, hw, net_markers in jobs:
        cache = FrameCache.for_dataset(root, CacheSpec.for_network(net, hw or arch_spec(arch).input_hw,
                                                                   markers=net_markers))
        paths = wanted[net]
        if check:
            stale = cache.stale(root, paths)
            bad = [(p, cache.entries[p].error) for p in paths if p in cache.entries and cache.entries[p].error
                   and p not in stale]
            incomplete |= bool(stale or bad)
            added, judged = f"{len(stale)} missing or stale", "-"
        else:
            with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                          console=console, transient=True) as bar:
                report = cache.build(root, paths, workers, bar)
            bad, added, judged = report.unreadable, str(report.added), str(report.scanned)
        size = cache.disk_bytes() if cache.folder.exists() else 0
        good = max(len(paths) - len(bad), 1)
        table.add_row(escape(cache.folder.name), str(len(paths)), added, judged, str(len(bad)),
                      f"{size / 1e6:.1f} MB", f"{size / good / 1e6:.3f} MB")
        report_unreadable(console, bad)
    console.print(table)
    if check and incomplete:
        raise typer.Exit(1)


def _cache_jobs(network: str, arch: str, model: Path | None, markers: str
                ) -> list[tuple[str, tuple[int, int] | None, str]]:
    """(network, input size or None for the arch's, markers) for each cache to build."""
    from clothcli.errors import ClothError
    from clothcli.learn.options import NETWORKS, check_markers

    if model is not None:
        from clothcli.learn.checkpoint import load_checkpoint
        from clothcli.learn.preprocess import markers_of

        doc = load_checkpoint(model)
        return [(doc["network"], tuple(doc["input_hw"]), markers_of(doc))]
    check_markers(markers)
    if network == "all":
        return [(n, None, markers) for n in NETWORKS]
    if network not in NETWORKS:
        raise ClothError(f"--network {network!r}: choose one of {', '.join(NETWORKS)} or all")
    return [(network, None, markers)]


def register(app: typer.Typer) -> None:
    data_import.register(data_app)  # `data import-icra18` (clothcli/cli/data_import.py)
    app.add_typer(data_app, name="data")
