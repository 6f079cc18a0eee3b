"""The exception tree of lidarinspect.

Every error a user can cause (a bad file, a wrong option, a missing extra) is a
:class:`LidarInspectError`. Messages name the file and say how to fix the problem;
the CLI prints them as one line and maps each class to an exit code.

::

    LidarInspectError
    ├── ReadError              a file could not be read (empty, truncated, corrupt)
    │   ├── TopicNotFound      a bag has no such topic
    │   └── NonFiniteError     NaN/inf coordinates where finite ones are required
    ├── WriteError             a file could not be written
    ├── UnsupportedFormat      no reader/writer for this extension or content
    ├── MissingField           a required per-point field is absent
    │   └── FieldScaleMismatch a field is there, on another scale than the model was trained on
    ├── SchemaMismatch         labels or names do not fit the class schema
    ├── PointCloudError        arrays of the wrong shape, dtype or length
    ├── ParameterError         an option value is out of range or malformed
    ├── MissingDependency      an optional extra is not installed (also ImportError)
    ├── MissingTool            a system program (a C++ compiler, a browser) is not installed
    └── RegistrationError      a scan could not be aligned with its design (no wrong answer given)
"""

from __future__ import annotations

import os

__all__ = [
    "LidarInspectError",
    "ReadError",
    "TopicNotFound",
    "NonFiniteError",
    "WriteError",
    "UnsupportedFormat",
    "MissingField",
    "FieldScaleMismatch",
    "SchemaMismatch",
    "PointCloudError",
    "ParameterError",
    "MissingDependency",
    "MissingTool",
    "RegistrationError",
]


def _where(path: object | None) -> str:
    if path is None:
        return ""
    if isinstance(path, (str, os.PathLike)):
        return f"{os.fspath(path)}: "
    name = getattr(path, "name", None)
    if isinstance(name, str):
        return f"{name}: "
    return "<stream>: "


class LidarInspectError(Exception):
    """Base of every error lidarinspect raises on purpose.

    ``path`` (optional) is the file concerned; it is prefixed to the message.
    ``exit_code`` is what the CLI exits with.
    """

    exit_code = 1

    def __init__(self, message: str, path: object | None = None) -> None:
        self.path = path
        self.detail = message
        super().__init__(_where(path) + message)


class ReadError(LidarInspectError):
    """A file could not be read: empty, truncated, corrupt or inconsistent."""

    exit_code = 3


class TopicNotFound(ReadError):
    """A ROS bag does not contain the requested topic (the message lists the topics it has)."""


class NonFiniteError(ReadError):
    """Coordinates contain NaN or inf. Drop them with ``nonfinite='drop'`` (CLI ``--drop-nonfinite``)."""


class WriteError(LidarInspectError):
    """A file could not be written; no partial output is left behind."""

    exit_code = 4


class UnsupportedFormat(LidarInspectError):
    """No reader or writer handles this extension or content."""

    exit_code = 5


class MissingField(LidarInspectError):
    """A required per-point field (e.g. ``label``) is absent."""

    exit_code = 6


class FieldScaleMismatch(MissingField):
    """A per-point field the model reads (e.g. ``intensity``) is on another scale than in training."""


class SchemaMismatch(LidarInspectError):
    """Labels or class names do not fit the class schema in use."""

    exit_code = 7


class PointCloudError(LidarInspectError, ValueError):
    """Arrays of the wrong shape, dtype or length were given to a point cloud."""

    exit_code = 8


class ParameterError(LidarInspectError, ValueError):
    """An option value is out of range or malformed."""

    exit_code = 2


class MissingDependency(LidarInspectError, ImportError):
    """An optional extra is not installed; the message gives the pip command."""

    exit_code = 9

    def __init__(self, package: str, extra: str, feature: str) -> None:
        super().__init__(
            f"{feature} needs the optional package '{package}'. "
            f"Install it with: pip install 'lidarinspect[{extra}]'"
        )
        self.package = package
        self.extra = extra


class MissingTool(LidarInspectError):
    """A system program is not installed; the message says how to install it or what to use instead."""

    exit_code = 10


class RegistrationError(LidarInspectError):
    """Registration of a scan to its design did not converge; the message gives the fitness reached
    and what to try (``--no-register`` when the scan is already in design coordinates, a coarser voxel,
    a rough initial pose)."""

    exit_code = 11
