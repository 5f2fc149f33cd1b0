"""Baselines to compare the paper's MPC with: a proportional stride without limb
constraints, and a controller that holds the home posture.

:class:`KeyPointStride` steers the body straight at the key point the current stride
period ends on (Eq. 17), from the pose measured at every tick, with no prediction and
no limb constraints. In the gait's model (Eq. 3) a stride u moves the body at
``Gamma_B' (S_l cos(Theta - Gamma_B S_z + Psi), S_l sin(...), S_z)``; over the time left
in the period, ``(1 - Gamma_B) T``, the body covers ``(1 - Gamma_B) u``. So the stride
that reaches the key point ``P`` from the measured pose ``z`` by the period's end is

    S_z  = wrap(Theta_P - Theta) / (1 - Gamma_B)
    S_l  = |P_xy - z_xy| / (1 - Gamma_B)
    Psi  = atan2(P_y - y, P_x - x) - (Theta - Gamma_B S_z)

each scaled by ``gain`` and with ``|S_l| <= max_stride``, ``|S_z| <= max_turn`` (and the
time left floored at ``min_time_left`` of the period, so the last tick of a period does
not divide by zero). It is what an engineer would write without the paper: a
time-to-go proportional law, safe only as long as the strides it asks for happen to
satisfy the limb constraints; the testbed's monitor says when they do not.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.exceptions import WelchError
from controllers.frames import wrap_angle
from controllers.interface import Action


@dataclasses.dataclass(frozen=True)
class KeyPointStrideConfig:
    gain: float = 1.0  # [-] on the stride that reaches the key point
    max_stride: float = 0.25  # [m] |S_l| cap
    max_turn: float = 0.6  # [rad] |S_z| cap
    min_time_left: float = 0.2  # [-] floor of 1 - Gamma_B

    def __post_init__(self):
        src = "controllers/baselines.py: KeyPointStrideConfig"
        for name, lo in (("gain", 0.0), ("max_stride", 0.0), ("max_turn", 0.0)):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > lo):
                raise WelchError(f"{src}.{name} = {v!r}, allowed (0, inf)")
        v = self.min_time_left
        if not (isinstance(v, int | float) and 0.0 < v <= 1.0):
            raise WelchError(f"{src}.min_time_left = {v!r}, allowed (0, 1]")


class KeyPointStride:
    """Proportional stride toward the period's key point (module docstring).

    A stride-level policy (``act(observation) -> u``), loadable as a plug-in:
    ``[controller] policy = "controllers.baselines:key_point_stride"``.
    """

    def __init__(self, config: KeyPointStrideConfig | None = None):
        self.config = config if config is not None else KeyPointStrideConfig()

    def reset(self, observation, task) -> None:
        del observation, task

    def act(self, observation) -> np.ndarray:
        c = self.config
        z = np.asarray(observation["pose"], dtype=float)
        p = np.asarray(observation["key_point"], dtype=float)
        gamma = float(np.asarray(observation["gamma"]).reshape(-1)[0])
        left = max(1.0 - gamma, c.min_time_left)
        s_z = c.gain * float(wrap_angle(p[2] - z[2])) / left
        s_z = min(max(s_z, -c.max_turn), c.max_turn)
        dx, dy = p[0] - z[0], p[1] - z[1]
        s_l = min(c.gain * math.hypot(dx, dy) / left, c.max_stride)
        psi = float(wrap_angle(math.atan2(dy, dx) - (z[2] - gamma * s_z)))
        return np.array([s_l, psi, s_z])

    __call__ = act


def key_point_stride(**options) -> KeyPointStride:
    """Plug-in factory: ``[controller.options]`` are the fields of KeyPointStrideConfig."""
    return KeyPointStride(KeyPointStrideConfig(**options))


class HoldHome:
    """A joint-level controller that holds the home posture with every cup on.

    The reference a robot standing still is measured against (the disturbance and limit
    tests use it: whatever moves the robot then comes from outside).
    """

    name = "hold home"

    def reset(self, observation, task) -> None:
        del observation, task

    def act(self, observation) -> Action:
        del observation
        return Action(q=np.zeros((6, 4)), suction=np.ones(6))
