"""Exceptions of the simulator wrapper (rooted in the controllers' tree)."""

from controllers.exceptions import ParameterError, SolverError, TrajectoryError, WelchError

WelchSimError = WelchError


class ScenarioError(WelchSimError):
    """A scenario file, flag or output directory is unusable."""


class ModelBuildError(WelchSimError):
    """The MJCF/URDF builder cannot produce a valid model."""


__all__ = [
    "ModelBuildError",
    "ParameterError",
    "ScenarioError",
    "SolverError",
    "TrajectoryError",
    "WelchSimError",
]
