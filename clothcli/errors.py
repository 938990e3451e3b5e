"""Errors a user can cause. The CLI turns each into one line on stderr and a non-zero exit."""


class ClothError(Exception):
    """Base of every error that is the user's input, data or hardware, not a bug in clothcli."""

    exit_code = 1


class SchemaError(ClothError):
    """The property schema file is malformed, of an unknown version, or a label does not fit it."""


class LabelError(ClothError):
    """A label assignment names an unknown property or a value outside its classes."""

    exit_code = 2


class RecordingError(ClothError):
    """An iteration file is missing, unreadable, truncated, or of an unknown format version."""


class CatalogError(ClothError):
    """The SQLite catalog is missing, corrupt, of a newer version, or disagrees with a request."""


class RigConfigError(ClothError):
    """A rig file is malformed: names the field and the reason."""


class SafetyError(ClothError):
    """A motion or force command would leave the configured workspace or exceed a limit; nothing was sent."""


class DeviceError(ClothError):
    """A device failed: timeout, dropped connection, protective stop, an error status from the peer."""


class DeviceNotConnectedError(DeviceError):
    """A device was asked to do something before `connect()` (or after `disconnect()` or a dropped link)."""


class ModelError(ClothError):
    """A model file is missing, not a clothcli checkpoint, or made for another schema, network or data."""


class DatasetError(ClothError):
    """A dataset to import is missing, of another layout, or its metadata is malformed (names file and field)."""
