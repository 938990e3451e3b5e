"""`clothcli review` and `clothcli show`: mark iterations valid / invalid, inspect one iteration."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from clothcli.cli.common import Command, console, data_root, open_catalog, parse_garment_id
from clothcli.errors import ClothError
from clothcli.review import selection, verdicts
from clothcli.store.catalog import CATALOG_FILENAME, Catalog

# matplotlib and the image libraries load inside the commands that draw: every other command starts faster


def _which(unreviewed: bool, all_: bool, default: str) -> str:
    if unreviewed and all_:
        raise ClothError("--unreviewed and --all exclude each other")
    return "all" if all_ else "unreviewed" if unreviewed else default


def _modes(set_verdict: str | None, accept_auto: bool, export_dir: Path | None) -> str:
    chosen = [name for name, on in (("--set", set_verdict is not None), ("--accept-auto", accept_auto),
                                    ("--export", export_dir is not None)) if on]
    if len(chosen) > 1:
        raise ClothError(f"{' and '.join(chosen)} exclude each other; give one")
    return chosen[0] if chosen else "interactive"


def _counts_table(title: str, counts: dict[str, int]) -> Table:
    table = Table(title=title)
    table.add_column("verdict")
    table.add_column("iterations", justify="right")
    for key, value in counts.items():
        table.add_row(key, str(value))
    return table


def register(app: typer.Typer) -> None:
    @app.command("review", cls=Command)
    def review_cmd(
        ctx: typer.Context,
        iterations: list[str] = typer.Argument(None, metavar="[ITER]...",
                                               help="With --set: ids, SESSION/INDEX or .h5 paths."),
        garment: str = typer.Option(None, "--garment", help="Only this garment's iterations."),
        session: str = typer.Option(None, "--session", help="Only this session's iterations."),
        unreviewed: bool = typer.Option(False, "--unreviewed", help="Only iterations without a verdict "
                                        "(the default of the interactive review and --accept-auto)."),
        all_: bool = typer.Option(False, "--all", help="Every selected iteration (the default of --export)."),
        set_verdict: str = typer.Option(None, "--set", metavar="valid|invalid",
                                        help="Record this verdict for the ITERs given, all or none."),
        accept_auto: bool = typer.Option(False, "--accept-auto",
                                         help="Record the automatic verdict for every unreviewed iteration."),
        export_dir: Path = typer.Option(None, "--export", metavar="DIR",
                                        help="Write one contact sheet PNG per selected iteration."),
        note: str = typer.Option("", "--note", help="With --set: a note saved with the verdict."),
        author: str = typer.Option("", "--author", help="Reviewer name (default: the login name)."),
        images: bool = typer.Option(None, "--images/--no-images",
                                    help="Show previews in the terminal (default: where it can)."),
    ) -> None:
        """Mark gripping iterations valid or invalid: interactively one at a time (keys v i s b n q),
        or in bulk with --set / --accept-auto; --export writes contact sheets."""
        mode = _modes(set_verdict, accept_auto, export_dir)
        if iterations and mode != "--set":
            raise ClothError("iterations are named only with --set valid|invalid")
        garment_id = parse_garment_id(garment) if garment is not None else None
        with open_catalog(ctx, create=False, readonly=None if mode == "--export" else False) as catalog:
            if mode == "--set":
                verdict = verdicts.check_verdict(set_verdict)
                rows = selection.resolve_refs(catalog, list(iterations or []))
                _refuse_unreadable(catalog, rows)
                verdicts.set_verdicts(catalog, rows, verdict, author=author, note=note)
                console.print(f"recorded {verdict} for {len(rows)} iteration(s)")
                return
            which = _which(unreviewed, all_, "all" if mode == "--export" else "unreviewed")
            rows = selection.select_iterations(catalog, garment_id, session, which)
            if mode == "--accept-auto":
                if which != "unreviewed":
                    raise ClothError("--accept-auto only fills in unreviewed iterations; drop --all")
                console.print(_counts_table("automatic verdicts accepted", verdicts.accept_auto(catalog, rows, author)))
            elif mode == "--export":
                _export(catalog, rows, export_dir)
            else:
                _interactive(catalog, rows, author, images)

    @app.command("show", cls=Command)
    def show_cmd(
        ctx: typer.Context,
        iteration: str = typer.Argument(..., metavar="ITER", help="An id, SESSION/INDEX, or a .h5 path."),
        out: Path = typer.Option(None, "--out", metavar="FILE.png", help="Where to write the contact sheet."),
        images: bool = typer.Option(None, "--images/--no-images", help="Show the sheet in the terminal."),
    ) -> None:
        """Show one iteration: its contact sheet (PNG) and its attributes as a table."""
        from clothcli.review.export import render_sheet, sheet_filename
        from clothcli.review.inspect import attributes, inspect_ref
        from clothcli.viz.terminal import show_image, terminal_can_show_images

        if out is not None and out.suffix.lower() != ".png":
            raise ClothError(f"--out {out}: the contact sheet is a PNG; name a .png file")
        root = data_root(ctx)
        catalog = Catalog.open(root, create=False, readonly=None) if (root / CATALOG_FILENAME).exists() else None
        try:
            insp = inspect_ref(catalog, iteration)
        finally:
            if catalog is not None:
                catalog.close()
        if out is None:
            out = Path(tempfile.gettempdir()) / "clothcli-sheets" / sheet_filename(insp.rec.session_id,
                                                                                  insp.rec.iteration_index)
        path = render_sheet(insp, out)
        table = Table(title=f"iteration {insp.ref}", show_header=False)
        table.add_column(style="bold")
        table.add_column()
        for key, value in attributes(insp):
            table.add_row(key, value)
        console.print(table)
        show_image(console, path, terminal_can_show_images(console) if images is None else images, "contact sheet")


def _refuse_unreadable(catalog: Catalog, rows: list) -> None:
    """A verdict says what a person saw in the recording: none is recorded on a file that cannot be read."""
    from clothcli.errors import RecordingError
    from clothcli.store.recording import verify_frames

    bad = []
    for row in rows:
        try:
            verify_frames(catalog.iteration_path(row))
        except RecordingError as exc:
            bad.append(f"{row.ref} ({str(exc).removeprefix(str(catalog.iteration_path(row)) + ': ')})")
    if bad:
        raise ClothError(f"{len(bad)} recording(s) cannot be read, so no verdict was recorded: {bad[0]}"
                         f"{f' and {len(bad) - 1} more' if len(bad) > 1 else ''}; `clothcli data check` lists them")


def _export(catalog: Catalog, rows: list, export_dir: Path) -> None:
    from clothcli.review.export import export_sheets

    with Progress(TextColumn("contact sheets"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=False) as progress:
        task = progress.add_task("export", total=len(rows))
        result = export_sheets(catalog, rows, export_dir, on_done=lambda _row: progress.advance(task))
    table = Table(title=f"contact sheets in {export_dir}")
    table.add_column("written", justify="right")
    table.add_column("failed", justify="right")
    table.add_row(str(len(result.written)), str(len(result.failed)))
    console.print(table)
    for ref, reason in result.failed:
        console.print(f"[red]failed[/] {ref}: {reason}", highlight=False, soft_wrap=True)
    if result.failed:
        raise ClothError(f"{len(result.failed)} of {len(rows)} recordings could not be read; the others were written")


def _interactive(catalog: Catalog, rows: list, author: str, images: bool | None) -> None:
    from clothcli.review.interactive import ReviewLoop
    from clothcli.review.keys import KeyReader
    from clothcli.viz.terminal import terminal_can_show_images

    if not rows:
        console.print("nothing to review here (use --all to go over reviewed iterations again)")
        return
    # decide about images (textual-image queries the terminal) before any key is read
    show_images = terminal_can_show_images(console) if images is None else images
    preview_dir = Path(tempfile.mkdtemp(prefix="clothcli-review-"))
    loop = None
    try:
        with KeyReader() as keys:
            loop = ReviewLoop(catalog, rows, console, keys, preview_dir, show_images, author)
            loop.run()
    except KeyboardInterrupt:
        decided = loop.summary.valid + loop.summary.invalid if loop is not None else 0
        console.print(f"interrupted; the {decided} verdict(s) recorded in this session are kept")
        raise typer.Exit(130) from None
    finally:
        shutil.rmtree(preview_dir, ignore_errors=True)
    summary = loop.summary
    done = "end of the queue" if summary.finished else "stopped"
    console.print(_counts_table(f"review {done}: this session", {"valid": summary.valid, "invalid": summary.invalid,
                                                                 "skipped": summary.skipped}))
