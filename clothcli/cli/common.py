"""What every command shares: the dataset root, the console, and opening the catalog."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import typer
from rich.console import Console
from typer.core import TyperCommand, TyperGroup

from clothcli.errors import ClothError
from clothcli.store.catalog import Catalog

DEFAULT_DATA_DIR = "./clothdata"
console = Console()
err_console = Console(stderr=True)


SEED_LIMIT = 2**32  # seeds are 0 <= s < 2**32: what numpy's and torch's generators take without loss


class _FlagsWithoutPlaceholder:
    """A flag takes no value: its help row shows none (typer prints `<bool>` there otherwise)."""

    def get_params(self, ctx):  # noqa: ANN001, ANN201 - click's signature
        params = super().get_params(ctx)
        for param in params:
            if getattr(param, "is_flag", False) and param.metavar is None:
                param.metavar = ""
        return params


class Command(_FlagsWithoutPlaceholder, TyperCommand):
    """Every clothcli command (`@app.command(..., cls=Command)`)."""


class Group(_FlagsWithoutPlaceholder, TyperGroup):
    """Every clothcli command group (`typer.Typer(cls=Group)`)."""


@dataclass
class AppState:
    data_root: Path
    data_explicit: bool = False  # --data (or CLOTHCLI_DATA) named the store, rather than the default


def state(ctx: typer.Context) -> AppState:
    root = ctx.find_root()
    obj = root.obj
    if not isinstance(obj, AppState):
        env = os.environ.get("CLOTHCLI_DATA")
        obj = AppState(Path(env or DEFAULT_DATA_DIR), data_explicit=env is not None)
        root.obj = obj
    return obj


def data_root(ctx: typer.Context) -> Path:
    root = state(ctx).data_root
    if root.exists() and not root.is_dir():
        raise ClothError(f"--data {root}: a file, not a dataset folder")
    return root


def open_catalog(ctx: typer.Context, create: bool = True, readonly: bool | None = False) -> Catalog:
    """The dataset's catalog. Commands that only read pass readonly=None: a read-only store opens read-only."""
    return Catalog.open(data_root(ctx), create=create, readonly=readonly)


def check_seed(value: int | None, option: str = "--seed") -> int | None:
    """Seeds are 0 <= s < 2**32 (None: not given)."""
    if value is not None and not 0 <= value < SEED_LIMIT:
        raise ClothError(f"{option} must lie in 0 .. {SEED_LIMIT - 1} (0 <= s < 2^32), got {value}")
    return value


def parse_garment_id(text: str) -> int:
    """Garment ids are non-negative integers; anything else is one clear line."""
    try:
        value = int(str(text).strip())
    except ValueError:
        raise ClothError(f"garment id {text!r} is not an integer") from None
    if value < 0:
        raise ClothError(f"garment id {value} is negative")
    return value
