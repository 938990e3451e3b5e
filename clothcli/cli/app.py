"""The `clothcli` command: one Typer app, one module per command group, every user error one line."""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import typer
from rich.markup import escape

from clothcli import __version__
from clothcli.children import STOP_SIGNALS, stop_signals_as_interrupt
from clothcli.cli import collect, data, explore, label, learn, review, rig, sim
from clothcli.cli.common import AppState, Group, err_console
from clothcli.errors import ClothError

app = typer.Typer(
    cls=Group,
    name="clothcli",
    help="Learn what clothes are made of by touch: collect GelSight gripping iterations, review, label, "
    "train and explore (Yuan et al., ICRA 2018).",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
    rich_markup_mode="rich",
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"clothcli {__version__}")
        raise typer.Exit()


@app.callback()
def main_callback(
    ctx: typer.Context,
    data_dir: Path = typer.Option(
        Path("./clothdata"), "--data", envvar="CLOTHCLI_DATA", help="Dataset root (catalog + recordings).",
        show_default=True,
    ),
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    source = getattr(ctx.get_parameter_source("data_dir"), "name", "")  # click's ParameterSource
    ctx.obj = AppState(data_root=data_dir, data_explicit=source in ("COMMANDLINE", "ENVIRONMENT"))


for module in (collect, review, label, learn, explore, data, sim, rig):
    module.register(app)


def run(argv: list[str] | None = None) -> int:
    """Run the CLI and return its exit code; ClothError becomes one line on stderr. SIGTERM and SIGHUP stop
    a command the way Ctrl-C does (exit 128 + the signal's number)."""
    received: list[int] = []
    try:
        with stop_signals_as_interrupt(received):
            code = _run(argv)
    except KeyboardInterrupt:  # a second signal while the command was already ending
        code = 130
    if received and code == 130:
        return 128 + int(received[0])
    return code


def _run(argv: list[str] | None) -> int:
    try:
        # standalone_mode=False: click hands back a `typer.Exit(code)` as the return value instead of raising
        result = app(args=argv, prog_name="clothcli", standalone_mode=False)
    except ClothError as exc:
        err_console.print(f"[bold red]error:[/] {escape(str(exc))}", highlight=False, soft_wrap=True)
        return exc.exit_code
    except KeyboardInterrupt:
        err_console.print("[yellow]interrupted[/]")
        return 130
    except typer.Exit as exc:
        return exc.exit_code
    except typer.Abort:
        err_console.print("aborted")
        return 1
    except Exception as exc:  # click usage errors: one line too, help only where nothing was given
        if not isinstance(exc, _click_exception()):
            raise
        ctx = getattr(exc, "ctx", None)
        if type(exc).__name__ == "NoArgsIsHelpError" or ctx is None:
            exc.show()
        else:
            err_console.print(f"[bold red]error:[/] {escape(usage_message(exc, ctx))} (see {ctx.command_path} "
                              "--help)", highlight=False, soft_wrap=True)
        return exc.exit_code
    return result if isinstance(result, int) else 0


def usage_message(exc: Exception, ctx) -> str:
    """Click's message, except where a negative number was taken for an option (`label -5`)."""
    option = getattr(exc, "option_name", None) or ""
    if type(exc).__name__ == "NoSuchOption" and option[1:].replace(".", "", 1).isdigit():
        if ctx.info_name == "label":
            return f"garment id {option} is negative; garment ids are 0 or more"
        return f"{option}: a negative number where an option or a non-negative value was expected"
    return exc.format_message()


def _click_exception() -> type:
    """Click's usage-error base: vendored inside typer since 0.2x, the `click` package before."""
    try:
        from typer._click.exceptions import ClickException
    except ImportError:
        from click import ClickException
    return ClickException


def main() -> None:
    code = run()
    for sig in (signal.SIGINT, *STOP_SIGNALS):  # the command is over: a late signal does not change how it ended
        signal.signal(sig, signal.SIG_IGN)
    sys.exit(code)
