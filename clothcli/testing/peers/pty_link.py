"""A serial cable in software: two pseudo-terminals joined back to back (what `socat pty,raw pty,raw` does).

A Modbus RTU server opens one end's path, the client the other's; both go through pyserial and the tty layer
exactly as they would with a USB-RS485 adapter, so RTU framing, CRCs and inter-frame timing are real.
Baud rate is not emulated (a pty moves bytes as fast as they come).
"""

from __future__ import annotations

import os
import pty
import select
import threading
import tty


class PtyLink:
    def __init__(self) -> None:
        self._masters: list[int] = []
        self._slaves: list[int] = []
        for _ in range(2):
            master, slave = pty.openpty()
            tty.setraw(slave)  # no echo, no line discipline: bytes pass as they are
            self._masters.append(master)
            self._slaves.append(slave)  # held open so a master never reads EIO between the peers' opens
        self.paths = tuple(os.ttyname(s) for s in self._slaves)
        self._running = threading.Event()
        self._running.set()
        self._thread = threading.Thread(target=self._pump, name="pty-link", daemon=True)
        self._thread.start()

    def _pump(self) -> None:
        a, b = self._masters
        other = {a: b, b: a}
        while self._running.is_set():
            try:
                ready, _, _ = select.select([a, b], [], [], 0.05)
                for fd in ready:
                    data = os.read(fd, 4096)
                    if data:
                        os.write(other[fd], data)
            except OSError:
                if not self._running.is_set():
                    return

    def close(self) -> None:
        self._running.clear()
        self._thread.join(timeout=2.0)
        for fd in self._masters + self._slaves:
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> PtyLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
