"""Single keypresses from the terminal, or lines where stdin is not a terminal (a pipe, a script).

On a tty the terminal goes to cbreak mode (no echo, no line buffering, but Ctrl-C still interrupts) for
as long as the reader is open, and is restored on every exit path. Escape sequences (arrow keys) are
read whole and reported as one unknown key. A note is read as a normal edited line.
"""

from __future__ import annotations

import os
import select
import sys
from typing import IO

ESCAPE = "\x1b"
CTRL_D = "\x04"
UNKNOWN = "?"


class KeyReader:
    def __init__(self, stdin: IO[str] | None = None):
        self.stdin = stdin if stdin is not None else sys.stdin
        self.fd = self.stdin.fileno()
        self.raw = os.isatty(self.fd)
        self._saved: list | None = None

    def __enter__(self) -> KeyReader:
        if self.raw:
            import termios
            import tty

            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc: object) -> None:
        self._restore()

    def _restore(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)

    def read_key(self) -> str | None:
        """One key, lower-cased; None at end of input (Ctrl-D or a closed pipe)."""
        if not self.raw:
            line = self.stdin.readline()
            if line == "":
                return None
            return line.strip()[:1].lower()
        data = os.read(self.fd, 1)
        if data in (b"", CTRL_D.encode()):
            return None
        if data == ESCAPE.encode():
            while select.select([self.fd], [], [], 0.05)[0]:
                os.read(self.fd, 16)
            return UNKNOWN
        if data[0] >= 0xC0:  # the lead byte of a multi-byte UTF-8 character: read it whole, not a command
            os.read(self.fd, 1 if data[0] < 0xE0 else 2 if data[0] < 0xF0 else 3)
            return UNKNOWN
        return data.decode("ascii", "replace").lower()

    def read_line(self) -> str | None:
        """A whole line (the terminal's own line editing and echo on); None at end of input."""
        if self.raw:
            self._restore()
        try:
            line = self.stdin.readline()
        finally:
            if self.raw:
                import tty

                tty.setcbreak(self.fd)
        return None if line == "" else line.rstrip("\n")
