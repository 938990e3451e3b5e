"""What every command shares: the dataset root, the console, and opening the catalog."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import typer
from rich.console import Console

from clothcli.errors import ClothError
from clothcli.store.catalog import Catalog

DEFAULT_DATA_DIR = "./clothdata"
console = Console()
err_console = Console(stderr=True)


@dataclass
class AppState:
    data_root: Path


def state(ctx: typer.Context) -> AppState:
    root = ctx.find_root()
    obj = root.obj
    if not isinstance(obj, AppState):
        obj = AppState(Path(os.environ.get("CLOTHCLI_DATA", DEFAULT_DATA_DIR)))
        root.obj = obj
    return obj


def data_root(ctx: typer.Context) -> Path:
    return state(ctx).data_root


def open_catalog(ctx: typer.Context, create: bool = True) -> Catalog:
    return Catalog.open(data_root(ctx), create=create)


def parse_garment_id(text: str) -> int:
    """Garment ids are non-negative integers; anything else is one clear line."""
    try:
        value = int(str(text).strip())
    except ValueError:
        raise ClothError(f"garment id {text!r} is not an integer") from None
    if value < 0:
        raise ClothError(f"garment id {value} is negative")
    return value
