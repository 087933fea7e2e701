"""Typed errors of the toolkit.

Every error a user can trigger derives from :class:`InvoptError`; the CLI prints
its message (which says what was expected, what was found and how to fix it)
and exits with status 2 instead of showing a traceback.
"""

from __future__ import annotations

__all__ = [
    "ConfigError",
    "ExecutorError",
    "ImportFormatError",
    "InfeasibleFitError",
    "InvoptError",
    "LogSchemaError",
    "NotFittedError",
    "OutputError",
    "PoseError",
    "RecordingError",
    "ReportDataError",
    "RobotDataError",
    "ShapeError",
    "UnknownNameError",
]


class InvoptError(Exception):
    """Base class of all errors the toolkit raises on bad input."""


class LogSchemaError(InvoptError, ValueError):
    """A log does not follow the schema of :mod:`invopt.log`.

    Attributes
    ----------
    column : str or None
        The offending column (or metadata key), when there is one.
    """

    def __init__(self, message: str, column: str | None = None) -> None:
        super().__init__(message)
        self.column = column


class ConfigError(InvoptError, ValueError):
    """A configuration key or value is invalid.

    Attributes
    ----------
    key : str or None
        Dotted name of the offending key.
    """

    def __init__(self, message: str, key: str | None = None) -> None:
        super().__init__(message)
        self.key = key


class UnknownNameError(InvoptError, KeyError):
    """A name (robot, controller, gait, format...) is not one of the valid names."""

    def __init__(self, kind: str, name: str, valid: list[str] | tuple[str, ...]) -> None:
        self.kind, self.name, self.valid = kind, name, list(valid)
        super().__init__(f"unknown {kind} {name!r}; valid names: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0])


class ShapeError(InvoptError, ValueError):
    """An array has the wrong shape ("expected (12, 12), found (12, 13) for H_X")."""


class NotFittedError(InvoptError, AttributeError):
    """An estimator was used before ``fit``."""


class InfeasibleFitError(InvoptError, RuntimeError):
    """An inverse problem or solver failed; the message names the cause and a remedy."""


class ImportFormatError(InvoptError, ValueError):
    """A foreign log file could not be imported (names the file, the fault and the fix)."""


class ExecutorError(InvoptError, RuntimeError):
    """Jobs could not be dispatched (a missing optional dependency, an unreachable cluster)."""


class OutputError(InvoptError, OSError):
    """An output path cannot be written, or writing it would destroy an input (an
    :class:`OSError` too, with the ``errno`` of the system's error when there is one).

    Attributes
    ----------
    path : str or None
        The output path.
    """

    def __init__(self, message: str, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path

    def __str__(self) -> str:  # OSError's would show errno and strerror instead
        return str(self.args[0])


class RobotDataError(InvoptError, FileNotFoundError):
    """A robot's data (its URDF in example-robot-data) is not installed or not where the
    distribution says (names the file expected and the reinstall command)."""


class ReportDataError(InvoptError, ValueError):
    """The data given to a report is inconsistent (names the field and the fix)."""


class PoseError(InvoptError, ValueError):
    """Link poses of a recording cannot be computed (joints that are not the URDF's)."""


class RecordingError(InvoptError, ValueError):
    """A recording cannot be written or read (names the cause and the fix)."""
