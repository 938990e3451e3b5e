"""What every driver shares: its config, the connection state, connect/disconnect, the context manager, and
the one error for a call on a device that is not connected.

A driver says `where` it is (for its error lines; `where_format` is filled from its config fields) and which
attribute holds its open link (`link_attribute`: a socket, client or stream, None when not connected). It
implements `_open` (connect; moves nothing), `_drop` (let go of the link at once; never raises, may be called
when nothing is open) and, where the device wants a goodbye, `_release` (called by `disconnect` before `_drop`,
only while connected). `connect` and `disconnect` may be called again; a connect that fails half-way drops what
it opened. A driver's config fields read as its attributes (`gripper.port`).
"""

from __future__ import annotations

import dataclasses
import threading
from typing import Any, ClassVar

from clothcli.errors import DeviceNotConnectedError


class DeviceDriver:
    config: Any = None
    where_format: ClassVar[str] = ""  # e.g. "WSG 50 at {host}:{port}", from the config's fields
    link_attribute: ClassVar[str] = ""  # e.g. "_sock": the attribute that holds the open link, None when closed

    def __init__(self, config: Any):
        self.config = config
        self._lock = threading.RLock()

    @property
    def where(self) -> str:
        fields = {f.name: getattr(self.config, f.name) for f in dataclasses.fields(self.config)} \
            if dataclasses.is_dataclass(self.config) else {}
        return self.where_format.format(**fields)

    @property
    def is_connected(self) -> bool:
        return getattr(self, self.link_attribute, None) is not None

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
