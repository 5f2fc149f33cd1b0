"""Computation latency: an action computed from tick k's observation acts at tick k + n.

``controller.latency_ticks = n`` makes the loop (``welch_sim.runner.Session``) apply
every action n control ticks after the observation it was computed from; the first n
ticks apply :func:`hold_action` (home targets, every cup on, no stride), the state a
run starts from. A controller that does nothing about it acts on a pose n ticks old
and runs its gait n ticks late.

:class:`PredictiveController` (``controller.latency_prediction = true``) is what a
controller can do about it with what it knows: it computes the action for the tick at
which it will act. It moves the observation n ticks ahead, to ``t + n ts``, with the
task's period, Gamma_B, reference and key point of that tick, and the pose predicted
by Eq. 3 from the measured one along the strides already sent but not yet applied
(exactly the integration of the kinematic model, so there the prediction is exact).
Measured joints, surface and cups stay those measured (a prediction of them would
need a model of the robot's dynamics).
"""

from __future__ import annotations

import collections
import dataclasses

import numpy as np

from controllers.interface import Action, ControllerError, Observation, Task
from controllers.stride import nominal_model


def hold_action() -> Action:
    """The action of a tick for which no computed action has arrived yet."""
    return Action(
        q=np.zeros((6, 4)),
        suction=np.ones(6),
        stride=(np.zeros(3), 0.0, 0.0),
        diagnostics={"mpc_status": "latency_hold"},
    )


def predict_pose(pose, strides, ts: float) -> np.ndarray:
    """Eq. 3 stepped over the pending strides ``(u, gamma, gamma_dot)``, one per tick.

    With u constant over a tick the right-hand side of Eq. 3 is constant along the
    solution (see :meth:`welch_sim.plant.KinematicPlant.apply`), so each tick is one
    exact Euler step.
    """
    z = np.asarray(pose, dtype=float).copy()
    for u, g, gd in strides:
        z = z + ts * nominal_model(z, u, g, gd)
    return z


class PredictiveController:
    """Wraps a stride-level controller so that it acts for the tick its action reaches.

    Args:
        inner: the controller (its actions must carry ``stride``).
        latency_ticks: n >= 1.
    """

    def __init__(self, inner, latency_ticks: int):
        if latency_ticks < 1:
            raise ControllerError(f"controllers/latency.py: latency_ticks = {latency_ticks}, >= 1")
        self.inner = inner
        self.n = int(latency_ticks)
        self.name = getattr(inner, "name", type(inner).__name__)
        self.task: Task | None = None
        self._pending: collections.deque = collections.deque(maxlen=self.n)
        self._period = 0

    def __getattr__(self, name):  # the inner controller's attributes (governor, gait, ...)
        return getattr(self.inner, name)

    def _ahead(self, obs: Observation) -> Observation:
        task = self.task
        t = obs.t + self.n * task.ts
        i, g = task.period_and_gamma(t, self._period)
        self._period = i
        return dataclasses.replace(
            obs,
            t=t,
            pose=predict_pose(obs.pose, self._pending, task.ts),
            reference=np.asarray(task.reference.pose(t), dtype=float),
            key_point=np.asarray(task.segmentation.poses[i + 1], dtype=float),
            period=i,
            gamma=g,
        )

    def reset(self, observation: Observation, task: Task) -> None:
        self.task = task
        self._period = 0
        self._pending.clear()
        hold = hold_action().stride
        for _ in range(self.n):
            self._pending.append(hold)
        self.inner.reset(self._ahead(observation), task)

    def act(self, observation: Observation) -> Action:
        action = self.inner.act(self._ahead(observation))
        if action.stride is None:
            raise ControllerError(
                f"{self.name}: latency prediction needs the action's stride (a stride-level "
                "controller)"
            )
        self._pending.append(action.stride)
        return action
