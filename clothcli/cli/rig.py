"""`clothcli rig check` and `clothcli calibrate gelsight`: check real devices, record a GelSight background."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from clothcli.cli.common import Command, Group, console
from clothcli.errors import ClothError, DeviceError

rig_app = typer.Typer(cls=Group, help="Check the devices of a rig file.", no_args_is_help=True)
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
