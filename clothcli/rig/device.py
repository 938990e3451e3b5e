"""What every driver shares: its config, the connection state, connect/disconnect, the context manager, and
the one error for a call on a device that is not connected.

A driver says `where` it is (for its error lines) and `is_connected`, and implements `_open` (connect; moves
nothing), `_drop` (let go of the link at once: close the socket, client, stream or child processes; never
raises, may be called when nothing is open) and, where the device wants a goodbye, `_release` (called by
`disconnect` before `_drop`, only while connected). `connect` and `disconnect` may be called again; a connect
that fails half-way drops what it opened. A driver's config fields read as its attributes (`gripper.port`).
"""

from __future__ import annotations

import threading
from typing import Any

from clothcli.errors import DeviceNotConnectedError


class DeviceDriver:
    config: Any = None

    def __init__(self, config: Any):
        self.config = config
        self._lock = threading.RLock()

    @property
    def where(self) -> str:
        raise NotImplementedError

    @property
    def is_connected(self) -> bool:
        raise NotImplementedError

    def _open(self) -> None:
        raise NotImplementedError

    def _drop(self) -> None:
        raise NotImplementedError

    def _release(self) -> None:
        """A polite goodbye before the link is dropped (e.g. stop a motion, announce the disconnect)."""

    def connect(self) -> None:
        with self._lock:
            if self.is_connected:
                return
            try:
                self._open()
            except BaseException:
                self._drop()
                raise

    def disconnect(self) -> None:
        with self._lock:
            try:
                if self.is_connected:
                    self._release()
            finally:
                self._drop()

    def not_connected(self) -> DeviceNotConnectedError:
        return DeviceNotConnectedError(f"{self.where}: not connected (connect() first)")

    def require_connected(self) -> None:
        if not self.is_connected:
            raise self.not_connected()

    def __enter__(self) -> Any:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.disconnect()

    def __getattr__(self, name: str) -> Any:
        config = self.__dict__.get("config")
        if config is not None and name in getattr(config, "__dataclass_fields__", {}):
            return getattr(config, name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")
