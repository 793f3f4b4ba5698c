"""The exception hierarchy of ilc_pin: every error a user can cause is an `IlcError`."""

from __future__ import annotations


class IlcError(Exception):
    """Base of all ilc_pin errors; its message says what was wrong and how to fix it."""


class ConfigError(IlcError):
    """A configuration value is missing, misspelt, of the wrong type or shape."""


class RobotError(IlcError):
    """A robot cannot be loaded: missing or malformed URDF, unknown name, unknown frame.

    field: where in a robot config section the bad value is (e.g. "payloads[0].frame"),
    if it came from one; the experiment builder turns it into a ConfigError with the path.
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


class ResultsError(IlcError):
    """A result folder is missing, incomplete or unreadable."""


class LinearizationError(IlcError):
    """The linearization along a trial is not finite; the learning loop stops cleanly."""


class MeasuredDataError(IlcError):
    """A measured trial (CSV, NPZ, ROS bag) cannot be read or does not fit the trial."""


class SolverError(IlcError):
    """The constrained update's QP solver did not solve; the learning loop stops cleanly
    (outcome `solver_failed`, with the solver's status), keeping every finished trial."""
