"""A gravity feedforward of the stance servos through their position targets.

Three or more position-controlled stance legs on a closed chain share the robot's weight
as their servos' gains and the targets' disagreements decide, not as the quasi-static
load model (:mod:`controllers.loads_model`, minimum-norm split) assumes. A position
servo with proportional gain kp produces ``kp (q_t - q) - kv qd``; leading its target by
``tau / kp`` makes it produce ``tau + kp (q_t - q) - kv qd``: at the commanded posture
it carries ``tau``. :class:`StanceFeedforward` wraps a joint-level controller and leads
each stance leg's targets by the model's servo torques at the measured joints and
heading over the servos' stance gain (and a restarted ramp's start, ``Action.q_from``,
by the lead of the targets sent the tick before, so that the servos restart from what
they were last sent, as a ramp that is not restarted does), so that the stance legs
hold the load the model
(and the load constraints built on it) prescribes, and are stiff (or compliant, with
``[physics] stance_stiffness``) only to the rest. The Dynamixel-P servos take no torque
feedforward in position mode (their feedforward gains are the trajectory's velocity and
acceleration), so the goal position's offset is how such a servo gets one.

A leg is in stance where its cup is commanded on and measured in contact (the rule by
which the physics plant lowers the stance gains); with fewer than three such legs the
targets go out as they are. Where the model cannot be evaluated (it raises
:class:`controllers.loads_model.LoadModelError` or returns non-finite torques) the
targets go out as they are too, and the tick is counted in ``skipped``, the first one
kept in ``first_skip`` (the runner reports both, summary.json
``stance_feedforward_skipped`` and its events).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.loads_model import LoadModel, LoadModelError, stance_loads


class StanceFeedforward:
    """``inner``'s actions with the stance legs' targets leading by ``tau / kp_stance``.

    Args:
        inner: a controller (``reset(observation, task)``, ``act(observation) ->
            Action``); its other attributes are reachable through the wrapper.
        load_model: the quasi-static load model of the robot, surface and payload.
        kp_stance: (4,) [N m/rad] the stance servos' proportional gains per joint kind
            q1..q4.
    """

    def __init__(self, inner, load_model: LoadModel, kp_stance):
        kp = np.asarray(kp_stance, dtype=float)
        if kp.shape != (4,) or not np.all(np.isfinite(kp) & (kp > 0.0)):
            raise ValueError(f"kp_stance must be 4 positive gains, got {kp_stance!r}")
        self.inner = inner
        self.model = load_model
        self.kp = kp
        self.name = getattr(inner, "name", type(inner).__name__)
        self.ticks = 0  # ticks with a feedforward applied
        self.skipped = 0  # stance ticks the model could not evaluate (targets unchanged)
        self.first_skip: tuple[float, str] | None = None  # ([s] its time, why)
        self._sent = np.zeros((6, 4))  # [rad] the lead of the targets sent last tick

    def __getattr__(self, name):  # the runner's optional hooks (request_gait, governor, ...)
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self, observation, task):
        self.ticks = self.skipped = 0
        self.first_skip = None
        self._sent = np.zeros((6, 4))  # [rad] the lead of the targets sent last tick
        return self.inner.reset(observation, task)

    def act(self, observation):
        return self.lead(observation, self.inner.act(observation))

    def lead(self, observation, action):
        """``action`` with the stance legs' targets leading by ``tau / kp_stance`` (as it
        is with fewer than three stance legs or where the model fails), and a restarted
        ramp's start (``q_from``, when given) by the lead the targets sent last tick had:
        the servos restart from what they were last sent, as a ramp that is not
        restarted does, whichever legs stood then and now."""
        led = np.zeros((6, 4))
        stance = (np.asarray(action.suction) > 0.5) & (np.asarray(observation.cups) > 0.5)
        if stance.sum() >= 3:
            try:
                tau = stance_loads(
                    self.model, np.asarray(observation.q), float(observation.pose[2]), stance
                ).torque
            except LoadModelError as exc:
                self._skip(observation, f"the load model failed: {exc}")
            else:
                if np.all(np.isfinite(tau)):
                    led[stance] = tau[stance] / self.kp
                    self.ticks += 1
                else:
                    self._skip(observation, "the load model's torques are not finite")
        sent, self._sent = self._sent, led
        if action.q_from is None and not led.any():
            return action
        q = np.array(action.q, dtype=float).reshape(6, 4) + led
        q_from = action.q_from
        if q_from is not None:
            q_from = np.array(q_from, dtype=float).reshape(6, 4) + sent
        return dataclasses.replace(action, q=q, q_from=q_from)

    def _skip(self, observation, why: str) -> None:
        self.skipped += 1
        if self.first_skip is None:
            self.first_skip = (float(observation.t), why)
