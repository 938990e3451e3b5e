"""`clothcli review` and `clothcli show`: mark iterations valid / invalid, inspect one iteration."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from clothcli.cli.common import Command, console, data_root, err_console, open_catalog, parse_garment_id
from clothcli.errors import ClothError
from clothcli.review import selection, verdicts
from clothcli.store.catalog import CATALOG_FILENAME, Catalog

# matplotlib and the image libraries load inside the commands that draw: every other command starts faster


def _which(unreviewed: bool, all_: bool, default: str) -> str:
    if unreviewed and all_:
        raise ClothError("--unreviewed and --all exclude each other")
    return "all" if all_ else "unreviewed" if unreviewed else default


def _modes(set_verdict: str | None, accept_auto: bool, export_dir: Path | None, web: bool = False) -> str:
    chosen = [name for name, on in (("--set", set_verdict is not None), ("--accept-auto", accept_auto),
                                    ("--export", export_dir is not None), ("--web", web)) if on]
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
        web: bool = typer.Option(False, "--web", help="Serve a review page (a grid of many iterations) on this "
                                 "machine and print its URL."),
        port: int = typer.Option(8765, "--port", help="With --web: the port (0: any free one)."),
        host: str = typer.Option("127.0.0.1", "--host", help="With --web: the address to listen on "
                                 "(other than loopback: reachable from the network, with a warning)."),
        per_page: int = typer.Option(48, "--per-page", min=1, max=500, help="With --web: iterations per page."),
        jobs: int = typer.Option(None, "--jobs", "-j", min=1,
                                 help="Processes drawing pictures (--web, --export; default: all cores)."),
    ) -> None:
        """Mark gripping iterations valid or invalid: interactively one at a time (keys v i s b n q),
        in a browser with --web (a grid, many at once), or in bulk with --set / --accept-auto;
        --export writes contact sheets."""
        mode = _modes(set_verdict, accept_auto, export_dir, web)
        if iterations and mode != "--set":
            raise ClothError("iterations are named only with --set valid|invalid")
        if jobs is not None and mode not in ("--web", "--export"):
            raise ClothError("--jobs applies to --web and --export")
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
                _export(catalog, rows, export_dir, jobs or _cores())
            elif mode == "--web":
                selected = _selection_text(garment_id, session, which, len(rows))
                catalog.close()
                _serve_web(data_root(ctx), [r.id for r in rows], selected, author, host, port, per_page,
                           jobs or _cores())
            else:
                _interactive(catalog, rows, author, images)

    @app.command("show", cls=Command)
    def show_cmd(
        ctx: typer.Context,
        iteration: str = typer.Argument(..., metavar="ITER", help="An id, SESSION/INDEX, or a .h5 path."),
        out: Path = typer.Option(None, "--out", metavar="FILE.png", help="Where to write the contact sheet."),
        images: bool = typer.Option(None, "--images/--no-images", help="Show the sheet in the terminal."),
        rrd_file: Path = typer.Argument(None, metavar="[FILE.rrd]", help="With --rerun: the recording to write."),
        rerun: bool = typer.Option(False, "--rerun",
                                   help="Write a rerun recording to FILE.rrd (with no FILE, open the rerun viewer "
                                   "where one can run); ITER may also be a session id. Needs clothcli[viz]."),
    ) -> None:
        """Show one iteration: its contact sheet (PNG) and its attributes as a table; or, with --rerun, its
        frames, gripper and contact curves, depth patch and candidates in the rerun viewer."""
        from clothcli.review.export import render_sheet, sheet_filename
        from clothcli.review.inspect import attributes, inspect_ref
        from clothcli.viz.terminal import show_image, terminal_can_show_images

        if out is not None and out.suffix.lower() != ".png":
            raise ClothError(f"--out {out}: the contact sheet is a PNG; name a .png file")
        root = data_root(ctx)
        if rrd_file is not None and not rerun:
            raise ClothError(f"{rrd_file}: a second argument is the rerun file of --rerun; add --rerun")
        if rerun:
            _show_rerun(root, iteration, rrd_file)
            return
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


def _cores() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def _selection_text(garment_id: int | None, session: str | None, which: str, n: int) -> str:
    parts = [f"garment {garment_id}" if garment_id is not None else "", f"session {session}" if session else ""]
    where = " · ".join(p for p in parts if p) or "all garments"
    return f"{n} {'unreviewed ' if which == 'unreviewed' else ''}iterations of {where}"


def _serve_web(root: Path, ids: list[int], selected: str, author: str, host: str, port: int, per_page: int,
               jobs: int) -> None:
    from clothcli.store.catalog import _user
    from clothcli.web.app import ReviewSite
    from clothcli.web.security import exposure_warning
    from clothcli.web.server import ReviewServer

    if not ids:
        console.print("nothing to review here (use --all to go over reviewed iterations again)")
        return
    warning = exposure_warning(host)
    site = ReviewSite(root, ids, author or _user(), selected, per_page=per_page, jobs=jobs)
    try:
        server = ReviewServer(site, host, port)
    except BaseException:
        site.close()
        raise
    if warning:
        err_console.print(f"[bold yellow]{warning}[/]", highlight=False, soft_wrap=True)
    console.print(f"review page for {selected}, {jobs} drawing process(es); Ctrl-C stops it", highlight=False)
    console.print(f"  {server.url}", highlight=False, soft_wrap=True, style="bold")
    before = _last_review_id(root)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    console.print(f"review page stopped; {_last_review_id(root) - before} review(s) were recorded in the catalog "
                  f"meanwhile, each committed as it was made", highlight=False)


def _last_review_id(root: Path) -> int:
    with Catalog.open(root, create=False) as catalog:
        return catalog.last_review_id()


def _show_rerun(root: Path, ref: str, out: Path | None) -> None:
    from clothcli.review.inspect import inspect_ref, inspect_row
    from clothcli.viz import rerun_log

    rerun_log.require_rerun()
    if out is not None and out.suffix.lower() != ".rrd":
        raise ClothError(f"--rerun {out}: a rerun recording is a .rrd file; name one")
    catalog = Catalog.open(root, create=False, readonly=None) if (root / CATALOG_FILENAME).exists() else None
    try:
        session = catalog.session(ref) if catalog is not None and "/" not in ref and not ref.isdigit() else None
        if session is not None:
            rows = catalog.iterations(session_id=ref)
            if not rows:
                raise ClothError(f"session {ref} has no iterations")
            inspections = [inspect_row(catalog, row) for row in rows]
        else:
            inspections = [inspect_ref(catalog, ref)]
    finally:
        if catalog is not None:
            catalog.close()
    what = f"session {ref}" if session is not None else f"iteration {inspections[0].ref}"
    name = ref.replace("/", "_") if session is not None else inspections[0].ref.replace("/", "_")
    if out is None and rerun_log.viewer_can_run():
        count = rerun_log.spawn_viewer(name, inspections, session=session is not None)
        console.print(f"{what}: {count} iteration(s) sent to the rerun viewer", highlight=False)
        return
    if out is None:
        out = Path(tempfile.gettempdir()) / "clothcli-rerun" / f"{name}.rrd"
        console.print("no display for the rerun viewer here: writing a file instead", highlight=False)
    count = rerun_log.write_rrd(out, name, inspections, session=session is not None)
    console.print(f"{what}: {count} iteration(s) in {out}  (open it with: rerun {out})", highlight=False,
                  soft_wrap=True)


def _export(catalog: Catalog, rows: list, export_dir: Path, jobs: int) -> None:
    from clothcli.review.export import export_sheets

    with Progress(TextColumn("contact sheets"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=False) as progress:
        task = progress.add_task("export", total=len(rows))
        result = export_sheets(catalog, rows, export_dir, on_done=lambda _row: progress.advance(task), jobs=jobs)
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
