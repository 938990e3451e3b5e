"""Running a loopback peer by hand: print where it listens, serve until Ctrl-C, then stop it cleanly."""

from __future__ import annotations

import threading
from collections.abc import Callable


def serve_in_foreground(banner: str, stop: Callable[[], None]) -> None:
    print(f"{banner} (Ctrl-C to stop)", flush=True)
    try:
        threading.Event().wait()
    except KeyboardInterrupt:
        pass
    finally:
        stop()
