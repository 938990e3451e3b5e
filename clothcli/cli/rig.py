"""`clothcli rig check | drivers | find` and `clothcli calibrate gelsight`: what drivers there are and what each
device of a rig file takes, what this machine can see, whether a rig's devices work, a GelSight's background."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from clothcli.cli.common import Command, Group, console
from clothcli.errors import ClothError, DeviceError

rig_app = typer.Typer(cls=Group, help="The drivers, the devices this machine sees, and checking a rig file's devices.",
                      no_args_is_help=True)
calibrate_app = typer.Typer(cls=Group, help="Record calibration data of the mounted sensors.", no_args_is_help=True)

RIG_OPTION_HELP = "Rig file (hardware/*.yaml)."


@rig_app.command("check", cls=Command)
def check_cmd(
    rig: Path = typer.Option(..., "--rig", help=RIG_OPTION_HELP),
    move: bool = typer.Option(False, "--move", help="Also make a small, limit-checked move of arm and gripper."),
    frames: int = typer.Option(5, "--frames", min=2, max=300, help="Frames to read from each camera."),
) -> None:
    """Connect to every device of a rig in turn, report what it found, end with a table of what works.

    Nothing moves unless --move; without it the arm is opened receive-only. Exits non-zero if any failed.
    """
    from clothcli.rig.check import check_rig
    from clothcli.rig.config import load_rig

    config = load_rig(rig)
    console.print(f"checking rig [bold]{escape(config.name)}[/] ({escape(str(rig))})"
                  + (" [yellow]with --move[/]" if move else ", moving nothing"))

    def show(report) -> None:
        mark = "[green]ok[/]" if report.ok else "[bold red]FAILED[/]"
        line = report.error
        if report.ok:
            line = f"{report.version}: {report.summary}" if report.version else report.summary
        console.print(f"  {report.kind:<8} {escape(report.driver):<10} {mark}  {escape(line)}", highlight=False)

    reports = check_rig(config, move=move, n_frames=frames, on_report=show)
    table = Table(title=f"rig {config.name}")
    for column in ("device", "driver", "status", "model / version", "found"):
        table.add_column(column)
    for r in reports:
        table.add_row(r.kind, r.driver, "[green]works[/]" if r.ok else "[bold red]failed[/]",
                      escape(" ".join(v for v in (r.model, r.version) if v)), escape(r.summary if r.ok else r.error))
    console.print(table)
    failed = [r.kind for r in reports if not r.ok]
    if failed:
        raise DeviceError(f"rig check: {len(failed)} of {len(reports)} devices failed ({', '.join(failed)})")


@rig_app.command("drivers", cls=Command)
def drivers_cmd(
    name: str = typer.Argument(None, help="Only this driver (e.g. wsg50)."),
    as_yaml: bool = typer.Option(False, "--yaml", help="Print each driver's rig-file block with every field, "
                                 "its default and its comment, instead of the tables."),
) -> None:
    """Every driver a rig file can name (`driver:`), its device kind, and its fields: type, unit, default, meaning."""
    from clothcli.rig.driver_config import describe_config, yaml_block
    from clothcli.rig.registry import all_drivers, unloadable_families

    drivers = [d for d in all_drivers() if name is None or d.name == name]
    if not drivers:
        known = sorted({d.name for d in all_drivers()})
        raise ClothError(f"no driver {name!r}; drivers: {', '.join(known)}")
    for entry in drivers:
        if as_yaml:
            console.print(escape(yaml_block(entry.kind, entry.name, entry.config)) + "\n", highlight=False,
                          soft_wrap=True)
            continue
        table = Table(title=f"[bold]{escape(entry.name)}[/] ({entry.kind}): {escape(entry.summary)}",
                      title_justify="left")
        for column in ("field", "type", "unit", "default", "meaning"):
            table.add_column(column, overflow="fold")
        for row in describe_config(entry.config):
            table.add_row(row.name, escape(row.type_text), escape(row.unit), escape(row.default_text), escape(row.doc))
        if not table.rows:
            table.add_row("(no fields)", "", "", "", "")
        console.print(table)
    for family, why in unloadable_families().items() if name is None else ():
        console.print(f"[yellow]{escape(family)}[/]: cannot be listed here ({escape(why)})")


@rig_app.command("find", cls=Command)
def find_cmd() -> None:
    """List the cameras, depth cameras and serial ports this machine sees, and how a rig file names each.

    Nothing is opened for streaming and nothing moves."""
    from clothcli.rig.find import find_all

    searches = find_all()
    table = Table(title="devices found")
    for column in ("kind", "address", "name", "details", "in a rig file"):
        table.add_column(column, overflow="fold")
    for search in searches:
        for found in search.found:
            table.add_row(found.kind, escape(found.address), escape(found.name), escape(found.details),
                          escape(found.rig_hint))
    if table.rows:
        console.print(table)
    else:
        console.print("nothing found: no V4L2 camera, no serial port" + "".join(
            f", no {search.what}" for search in searches if not search.skipped and search.what not in
            ("V4L2 cameras", "serial ports")))
    for search in searches:
        if search.skipped:
            console.print(f"{search.what}: not searched, {escape(search.skipped)}", highlight=False)


@calibrate_app.command("gelsight", cls=Command)
def calibrate_gelsight_cmd(
    rig: Path = typer.Option(..., "--rig", help=RIG_OPTION_HELP),
    out: Path = typer.Option(None, "--out", help="PNG to write (default: the rig file's tactile.background, "
                             "else calibration/<sensor_id>_background.png beside the rig file)."),
    frames: int = typer.Option(10, "--frames", min=1, max=300, help="Frames averaged into the background."),
    force: bool = typer.Option(False, "--force", help="Replace an existing background file."),
) -> None:
    """Record the background (no-contact) frame of the mounted GelSight: nothing may touch the gel."""
    from clothcli.rig.config import load_rig
    from clothcli.rig.opencv_gelsight import save_background
    from clothcli.rig.registry import RigContext, build_device

    config = load_rig(rig)
    sensor = build_device(config.devices["tactile"], RigContext(config=config))
    sensor_id = getattr(sensor, "sensor_id", "gelsight")
    if out is None:
        configured = getattr(getattr(sensor, "config", None), "background", None)
        out = configured or Path(config.path).resolve().parent / "calibration" / f"{sensor_id}_background.png"
    if out.exists() and not force:
        raise ClothError(f"{out} exists; pass --force to replace it")
    sensor.connect()
    try:
        capture = getattr(sensor, "capture_background", None)
        background = capture(frames) if callable(capture) else sensor.read().image_rgb
    finally:
        sensor.disconnect()
    save_background(out, background)
    table = Table(title=f"GelSight background of {sensor_id}")
    for column in ("file", "size", "frames averaged", "mean RGB"):
        table.add_column(column)
    mean = background.reshape(-1, 3).mean(axis=0)
    table.add_row(escape(str(out)), f"{background.shape[1]}x{background.shape[0]}", str(frames),
                  ", ".join(f"{v:.0f}" for v in mean))
    console.print(table)


def register(app: typer.Typer) -> None:
    app.add_typer(rig_app, name="rig")
    app.add_typer(calibrate_app, name="calibrate")
