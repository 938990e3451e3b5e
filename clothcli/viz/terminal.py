"""Images in the terminal through textual-image (Sixel, Kitty graphics, or coloured half cells).

textual-image picks the best protocol the terminal answers to when it is first imported (it queries the
terminal, reading its answer from stdin), so `load_terminal_images` is called once, before any key is
read. Where no image can be shown (not a terminal, TERM=dumb, CLOTHCLI_IMAGES=0, or the library is
missing) callers print the PNG's path instead.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Any

from rich.console import Console

IMAGES_ENV = "CLOTHCLI_IMAGES"


def terminal_can_show_images(console: Console) -> bool:
    if os.environ.get(IMAGES_ENV, "").strip().lower() in ("0", "no", "off", "false"):
        return False
    if not console.is_terminal or os.environ.get("TERM", "") in ("", "dumb") or not _terminal_has_size():
        return False
    return load_terminal_images() is not None


def _terminal_has_size() -> bool:
    """A terminal that reports 0 columns or rows (`script`, some CI terminals) cannot place an image."""
    try:
        size = os.get_terminal_size(sys.__stdout__.fileno())
    except (OSError, ValueError, AttributeError):
        return False
    return size.columns > 0 and size.lines > 0


def load_terminal_images() -> Any | None:
    """The textual-image renderable class best suited to this terminal, or None where it is missing.

    Also asks the terminal for its cell size now: textual-image would otherwise ask at the first image,
    reading the answer from stdin while the reviewer may already be typing keys.
    """
    # a terminal that does not answer is normal; textual-image logs that with a traceback
    logging.getLogger("textual_image").addHandler(logging.NullHandler())
    logging.getLogger("textual_image").propagate = False
    try:
        from textual_image.renderable import Image
    except Exception:  # noqa: BLE001 - any import-time failure (no tty answer, missing lib) means no images
        return None
    try:
        from textual_image._terminal import get_cell_size

        get_cell_size()  # cached by textual-image after the first call
    except Exception:  # noqa: BLE001 - private helper moved or failed: the first image asks instead
        pass
    return Image


def image_renderable(path: Path, console: Console, max_width_cells: int = 160) -> Any:
    image_cls = load_terminal_images()
    if image_cls is None:
        raise RuntimeError("textual-image is not available")
    return image_cls(str(path), width=min(console.width, max_width_cells), height="auto")


def show_image(console: Console, path: Path, enabled: bool, label: str = "preview") -> None:
    """Show the PNG inline where the terminal can; always say where it lies so it can be opened."""
    if enabled and _terminal_has_size() and load_terminal_images() is not None:
        console.print(image_renderable(path, console))
    console.print(f"{label}: {path}", highlight=False, soft_wrap=True)
