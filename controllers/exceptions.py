"""Exception tree shared by the controllers and the simulator wrapper."""


class WelchError(Exception):
    """Base class of every error raised on purpose by welch-sim."""


class KeyedError(WelchError):
    """An error about one configuration value: ``key`` (``gait.duty``) and ``rule``
    (``must be in (0, 1), got 1.5``) are the parts of its message, for a caller that
    names the value's source (a scenario file, a command-line flag) itself; None where
    the message does not name one value."""

    def __init__(self, message: str, key: str | None = None, rule: str | None = None):
        super().__init__(message)
        self.key = key
        self.rule = rule

    @classmethod
    def of(cls, key: str, rule: str):
        """The error ``"<key>: <rule>"`` with its parts kept."""
        return cls(f"{key}: {rule}", key=key, rule=rule)


class ParameterError(WelchError):
    """A robot parameter file is missing a key or holds a value outside its rule."""


class TrajectoryError(WelchError):
    """A reference trajectory (file or definition) is unusable."""


class SolverError(WelchError):
    """A controller was configured in a way no solver can honour."""
