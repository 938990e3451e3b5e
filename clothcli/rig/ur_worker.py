"""ur_rtde in a child process, behind a small request/reply channel with a deadline on every call.

Why. ur_rtde's constructors hold Python's GIL while they wait on a socket with no timeout, it blocks in
moveL for as long as the controller does not say the move is done, and a malformed packet makes it throw on
its receive thread, which aborts the whole process (std::length_error, found against the loopback peer).
None of that can be caught in the process that runs it. So clothcli runs it in a child: the parent sends one
JSON line per call and waits for the reply line at most the call's deadline; a child that overruns it is
killed, one that dies is reported with its signal and last words, and either way the caller gets one
DeviceError line. The parent is the watchdog; the child never needs one.

Child side: `python -m clothcli.rig.ur_worker`. The reply channel is the child's original stdout; what
ur_rtde itself prints goes to stderr (a temporary file the parent reads the last line of after a crash).
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any

from clothcli.errors import DeviceError

START_TIMEOUT_S = 20.0  # a fresh interpreter importing ur_rtde, on a loaded machine


class WorkerTimeout(DeviceError):
    """A call did not answer within its deadline; the child was stopped."""


class WorkerDied(DeviceError):
    """The child ended (crashed) while a call was in flight."""


class URWorker:
    """One child process holding ur_rtde objects; `call` is the only way to reach them."""

    def __init__(self, where: str, name: str):
        self.where, self.name = where, name  # e.g. "UR controller 10.0.0.2", "receive interface"
        self._proc: subprocess.Popen | None = None
        self._stderr: Any = None
        self._buffer = b""

    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> URWorker:
        self._stderr = tempfile.TemporaryFile()
        self._proc = subprocess.Popen([sys.executable, "-m", "clothcli.rig.ur_worker"], stdin=subprocess.PIPE,
                                      stdout=subprocess.PIPE, stderr=self._stderr, start_new_session=True)
        self.call("hello", START_TIMEOUT_S, what="start-up")
        return self

    def call(self, op: str, timeout_s: float, what: str | None = None, **args: Any) -> Any:
        """Run `op` in the child; its value, or DeviceError (WorkerTimeout, WorkerDied) within `timeout_s`."""
        what = what or op
        if not self.alive:
            raise DeviceError(f"{self.where}: the {self.name} is not running (connect again)")
        try:
            self._proc.stdin.write((json.dumps({"op": op, "args": args}) + "\n").encode())
            self._proc.stdin.flush()
        except OSError:
            raise self._died(what) from None
        line = self._read_line(time.monotonic() + timeout_s, what, timeout_s)
        reply = json.loads(line)
        if not reply.get("ok"):
            raise DeviceError(f"{self.where}: {reply.get('error', 'unknown error')}")
        return reply.get("value")

    def _read_line(self, deadline: float, what: str, timeout_s: float) -> bytes:
        fd = self._proc.stdout.fileno()
        while b"\n" not in self._buffer:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                self.kill()
                raise WorkerTimeout(f"{self.where}: {what} did not answer within {timeout_s:g} s "
                                    f"(controller silent or hung); the {self.name} was stopped")
            ready, _, _ = select.select([fd], [], [], remaining)
            if not ready:
                continue
            chunk = os.read(fd, 65536)
            if not chunk:
                raise self._died(what)
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return line

    def _died(self, what: str) -> WorkerDied:
        code = None
        if self._proc is not None:
            try:
                code = self._proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:  # its stdout closed, yet it lives on: it is of no use now
                os.killpg(self._proc.pid, signal.SIGKILL)
                code = self._proc.wait()
        how = f"signal {signal.Signals(-code).name}" if code is not None and code < 0 else f"exit code {code}"
        last = self.last_words()
        self.close()
        return WorkerDied(f"{self.where}: ur_rtde crashed during {what} ({how}" + (f": {last}" if last else "")
                          + f"); the {self.name} is gone, connect again")

    def last_words(self) -> str:
        if self._stderr is None:
            return ""
        self._stderr.seek(0)
        lines = [ln.strip() for ln in self._stderr.read().decode(errors="replace").splitlines() if ln.strip()]
        return lines[-1][:200] if lines else ""

    def kill(self) -> None:
        if self.alive:
            os.killpg(self._proc.pid, signal.SIGKILL)
        self.close()

    def close(self, timeout_s: float = 2.0) -> None:
        """End the child: ask it to quit, then kill it if it does not."""
        proc, self._proc = self._proc, None
        if proc is None:
            return
        try:
            if proc.poll() is None:
                try:
                    proc.stdin.write(b'{"op": "quit", "args": {}}\n')
                    proc.stdin.flush()
                except OSError:
                    pass
                try:
                    proc.wait(timeout=timeout_s)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait()
        finally:
            for stream in (proc.stdin, proc.stdout):
                try:
                    stream.close()
                except OSError:
                    pass
            if self._stderr is not None:
                self._stderr.close()
                self._stderr = None
            self._buffer = b""


# --- the child ---------------------------------------------------------------------------------------------
class _Child:
    """The ur_rtde objects of one worker and the operations on them."""

    def __init__(self) -> None:
        self.receive: Any = None
        self.control: Any = None

    def hello(self) -> str:
        import rtde_control  # noqa: F401 - both import here, so a broken install shows at start-up
        import rtde_receive  # noqa: F401

        return "ur_rtde"

    def open_receive(self, host: str, frequency_hz: float, variables: list[str]) -> None:
        import rtde_receive

        self.receive = rtde_receive.RTDEReceiveInterface(host, frequency_hz, variables)

    def snapshot(self) -> dict[str, Any]:
        r = self.receive
        return {"connected": bool(r.isConnected()), "timestamp": float(r.getTimestamp()),
                "pose": list(r.getActualTCPPose()), "robot_mode": int(r.getRobotMode()),
                "safety_mode": int(r.getSafetyMode()), "safety_bits": int(r.getSafetyStatusBits())}

    def open_control(self, host: str, frequency_hz: float, tcp_offset: list[float] | None) -> None:
        import rtde_control

        self.control = rtde_control.RTDEControlInterface(host, frequency_hz)
        if tcp_offset is not None:
            self.control.setTcp(list(tcp_offset))

    def move_l(self, pose: list[float], speed_m_s: float, accel_m_s2: float) -> bool:
        return bool(self.control.moveL(list(pose), speed_m_s, accel_m_s2, False))

    def stop_l(self, decel_m_s2: float) -> None:
        self.control.stopL(decel_m_s2, False)

    def close(self) -> None:
        for interface in (self.control, self.receive):
            if interface is not None:
                try:
                    interface.disconnect()
                except RuntimeError:
                    pass  # already gone
        self.control = self.receive = None


def serve() -> None:
    """Answer requests on the original stdout until `quit` or the end of stdin."""
    replies = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)  # ur_rtde's own prints go to stderr, never into the reply channel
    child = _Child()
    for line in sys.stdin:
        request = json.loads(line)
        op, args = request["op"], request.get("args", {})
        if op == "quit":
            child.close()
            break
        try:
            value = getattr(child, op)(**args)
            reply = {"ok": True, "value": value}
        except (RuntimeError, ValueError, TypeError, AttributeError, ImportError) as exc:
            reply = {"ok": False, "error": (str(exc).strip().splitlines() or [type(exc).__name__])[0]}
        replies.write(json.dumps(reply) + "\n")
        replies.flush()


if __name__ == "__main__":
    serve()
