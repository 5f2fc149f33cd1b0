"""Exceptions of the simulator wrapper (rooted in the controllers' tree)."""

from controllers.exceptions import (
    KeyedError,
    ParameterError,
    SolverError,
    TrajectoryError,
    WelchError,
)

WelchSimError = WelchError


def one_line(exc: BaseException) -> str:
    """``"Type: message"`` of an exception on one line (whitespace runs collapsed)."""
    msg = " ".join(str(exc).split())
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


class ScenarioError(KeyedError):
    """A scenario file, flag or output directory is unusable.

    ``key`` (``run.duration``) and ``rule`` (``must be > 0, got -1``) are the parts of a
    ``"<file>: <key>: <rule>"`` message, for a caller that names the value's real source
    (a command-line flag) instead; None where the message is not of that form.
    """


class ModelBuildError(WelchSimError):
    """The MJCF/URDF builder cannot produce a valid model."""


__all__ = [
    "ModelBuildError",
    "ParameterError",
    "ScenarioError",
    "SolverError",
    "TrajectoryError",
    "WelchSimError",
    "one_line",
]
