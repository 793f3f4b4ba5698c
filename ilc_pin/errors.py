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


#: The most characters of a user's value that a message echoes (`cut`).
ECHO_LIMIT = 80


def cut(value: object, limit: int = ECHO_LIMIT) -> str:
    """`value` as text for a message, at most about `limit` characters: a longer text keeps
    its start and end around an ellipsis and says its total length, so an error about a
    40 KB value stays one short line. Control characters (NUL, newlines) are escaped."""
    text = value if isinstance(value, str) else str(value)
    n = len(text)
    if not text.isprintable():
        text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    if len(text) > limit:
        head, tail = text[:limit * 3 // 4], text[-(limit // 4):]
        text = f"{head}...{tail} ({n} characters)"
    return text
