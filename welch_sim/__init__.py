"""welch-sim: the MuJoCo side of the WelCH testbed (models, closed loop, outputs, CLI)."""

__version__ = "0.1.0"
