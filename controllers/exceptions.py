"""Exception tree shared by the controllers and the simulator wrapper."""


class WelchError(Exception):
    """Base class of every error raised on purpose by welch-sim."""


class ParameterError(WelchError):
    """A robot parameter file is missing a key or holds a value outside its rule."""


class TrajectoryError(WelchError):
    """A reference trajectory (file or definition) is unusable."""


class SolverError(WelchError):
    """A controller was configured in a way no solver can honour."""
