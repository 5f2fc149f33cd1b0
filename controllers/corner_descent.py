"""Wall to floor at an inside corner: the floor-to-wall transition played backwards.

A joint-level plug-in (``[controller] policy = "controllers.corner_descent:make"``,
``level = "joint"``) for a robot that starts on the wall of a corner scene
(``corner_wall``: the plant measures in the wall's frame, x along the wall, y up, the
edge at y = 0) in the transition's wall stance, every joint 0, six cups on the glass.
Phases:

* ``transition``: :func:`controllers.corner_plan.wall_to_floor_plan` (the forward plan
  backwards: the same states in the opposite order, each cup's path planned for its own
  direction, suction released before a cup lifts and on as it arrives, so a cup grips
  its new plane before the next lets go of its old one) played by
  :class:`controllers.corner_transition.CornerTransition`, ending in the walk's nominal
  stance on the floor (every joint 0); then ``hold`` [s] standing in it.
* the switch: the first tick after the hold asks for the floor's frame
  (``diagnostics["support_plane"] = "floor"``); from then on the plant measures the pose,
  height and fall on the floor.
* ``stand``: six cups on the floor, every joint 0, to the run's end.

The plan starts from the measured pose: the stop (the end of the task's reference, the
scenario's ``[reference]``) is the plan's wall stance, and the measured pose's offset
from it (its height up the wall, its heading) moves the plan's start and wall azimuth
(the body sags on the wall under its weight; the floor cups then still arrive on the
floor).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.corner_plan import (
    TransitionDesign,
    TransitionPlan,
    nominal_foothold,
    wall_to_floor_plan,
)
from controllers.corner_transition import CornerTransition, TransitionTiming
from controllers.geometry import N_LEGS, RobotGeometry
from controllers.interface import Action
from controllers.reach import CornerPose

FLOOR = "floor"
HOLD = 1.0  # [s] standing on the floor after the transition, before the switch
#: [m] an arriving cup's press into its plane (TransitionTiming.press). Measured on
#: wall_to_floor: with the forward's 2 mm a cup arriving on the floor lifts a neighbour
#: (smallest pull-off margin 0.0001); with 1 mm 0.095, every cup sealed on arrival.
DESCENT_PRESS = 0.001


def measured_plan(geom: RobotGeometry, design: TransitionDesign, pose, stop) -> TransitionPlan:
    """The wall-to-floor plan from the measured wall-frame ``pose`` (x, y, theta), the
    plan's wall stance being at ``stop`` (x, y, theta): the wall azimuth turned by the
    heading's offset, the start's height above the floor moved by the offset up the
    wall, the cups at the walk's nominal stance under that start."""
    dth = float(pose[2]) - float(stop[2])
    dth = math.atan2(math.sin(dth), math.cos(dth))
    d = dataclasses.replace(design, wall_azimuth=design.wall_azimuth - dth)
    plan = wall_to_floor_plan(geom, d)
    dist, height, pitch = plan.start_pose
    start = (dist, height + float(pose[1]) - float(stop[1]), pitch)
    cp = CornerPose(*start, plan.wall_azimuth)
    holds = tuple(nominal_foothold(j, cp, "wall", geom) for j in range(1, N_LEGS + 1))
    return dataclasses.replace(plan, start_pose=start, start_holds=holds)


class CornerDescent:
    """The reverse transition, the switch to the floor's frame, standing (module
    docstring). A subclass plays another plan (:meth:`plan_from`) and switches to
    another plane (:attr:`final_plane`)."""

    final_plane = FLOOR

    def __init__(
        self,
        geom: RobotGeometry | None = None,
        timing: TransitionTiming | None = None,
        design: TransitionDesign | None = None,
        hold: float = HOLD,
    ):
        self.geom = RobotGeometry.from_params() if geom is None else geom
        self.timing = TransitionTiming(press=DESCENT_PRESS) if timing is None else timing
        self.design = TransitionDesign() if design is None else design
        number = isinstance(hold, int | float) and not isinstance(hold, bool)
        if not (number and math.isfinite(hold) and hold >= 0):
            raise ValueError(f"hold = {hold!r}: allowed a finite number of seconds >= 0")
        self.hold = float(hold)
        self.transition = CornerTransition(
            self.geom, self.design, self.timing, plan=self.plan_from(None, None)
        )
        self.phase = "transition"
        self.t_switch: float | None = None

    @property
    def switch_time(self) -> float:
        """[s] after the start: the transition's end plus the hold."""
        return self.transition.duration + self.hold

    def plan_from(self, pose, stop) -> TransitionPlan:
        """The plan from the measured pose ``pose`` with the plan's start at ``stop``
        (both None: the plan as designed)."""
        if pose is None:
            return wall_to_floor_plan(self.geom, self.design)
        return measured_plan(self.geom, self.design, pose, stop)

    def reset(self, observation, task=None) -> None:
        pose = np.asarray(observation.pose, dtype=float)
        stop = pose if task is None else task.reference.pose(task.reference.t_end)
        plan = self.plan_from(pose, stop)
        self.transition = CornerTransition(self.geom, self.design, self.timing, plan=plan)
        self.transition.reset(observation)
        self.phase = "transition"
        self.t_switch = None

    def act(self, observation) -> Action:
        t = float(observation.t)
        a = self.transition.act(observation)
        if self.phase == "transition":
            if t - self.transition.t0 < self.switch_time - 1e-9:
                return Action(q=a.q, suction=a.suction, diagnostics={"corner_phase": "transition"})
            self.phase = "stand"
            self.t_switch = t
        return Action(
            q=a.q, suction=np.ones(N_LEGS), diagnostics={"support_plane": self.final_plane}
        )


def make(**options) -> CornerDescent:
    """The plug-in factory (``[controller.options]``: ``hold`` and the fields of
    :class:`controllers.corner_transition.TransitionTiming`; ``press`` defaults to
    :data:`DESCENT_PRESS`)."""
    own = {k: options.pop(k) for k in ("hold",) if k in options}
    timing = TransitionTiming(**{"press": DESCENT_PRESS, **options})
    return CornerDescent(timing=timing, **own)
