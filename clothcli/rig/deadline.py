"""A reader thread for blocking device calls, so that a caller can give up after a deadline.

Camera libraries (OpenCV's VideoCapture.read, libfreenect2's waitForNewFrame) block in the kernel or in USB
when a device stops streaming, and release the GIL while they do. Each such call runs on one daemon thread per
device, and the caller waits for it at most its deadline. A daemon thread (not a ThreadPoolExecutor, whose
threads are joined at exit) so that a device stuck in the kernel can never keep the process from exiting.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable
from typing import Any


class DeadlineThread:
    def __init__(self, name: str):
        self._jobs: queue.Queue = queue.Queue()
        threading.Thread(target=self._run, name=name, daemon=True).start()

    def _run(self) -> None:
        while True:
            job = self._jobs.get()
            if job is None:
                return
            fn, box, done = job
            try:
                box.append((True, fn()))
            except BaseException as exc:  # noqa: BLE001 - handed back to the caller
                box.append((False, exc))
            done.set()

    def call(self, fn: Callable[[], Any], timeout_s: float) -> tuple[bool, Any]:
        """(finished, result); finished is False when fn is still running after timeout_s (it goes on, and
        calls queued after it wait behind it)."""
        box: list = []
        done = threading.Event()
        self._jobs.put((fn, box, done))
        if not done.wait(timeout_s):
            return False, None
        ok, value = box[0]
        if not ok:
            raise value
        return True, value

    def close(self) -> None:
        self._jobs.put(None)
