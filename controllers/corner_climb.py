"""Floor to wall and up it: :class:`controllers.corner_transition.CornerTransition`, then
the paper's controller (MPC, tripod gait, IK) climbing in the wall's support frame.

A joint-level plug-in (``[controller] policy = "controllers.corner_climb:make"``). Phases:

* ``transition``: the corner transition, joint targets open loop in time, ending with all
  six cups on the glass in the walk's nominal stance (every joint 0: the paper
  controller's home stance, now on the wall); then ``hold`` [s] standing in it.
* the switch: the first tick after the hold, the action's diagnostics carry
  ``support_plane = "wall"``; the runner then measures in the wall plane's frame
  (:meth:`welch_sim.plant.PhysicsPlant.set_support_plane`: the observation's pose,
  height and surface normal, the fall check) from the next observation on, and every
  later action carries the same key.
* ``climb``: the paper's controller (:func:`controllers.paper.paper_controller`) is
  reset with the first observation in the wall frame and its own task: a straight line
  from the pose it measures there, ``climb`` [m] up the wall (+y of the wall frame, the
  heading held) at ``climb_speed`` [m/s], cut into stride periods by Eq. 17 on the
  control grid as the runner cuts a scenario's reference. It sees the runner's
  observation with the reference, key point, period and Gamma_B of that task.
* ``stand``: from the climb's last period end on (the reference's end; every leg in
  stance), the last joint targets held with all six cups on, to the run's end. (A
  reference held at the top inside the task would make its last period a long one, in
  which the MPC, seeing Gamma_B's slow rate over its horizon, takes the longest stride to
  catch up and overshoots the top: 69 mm measured.)

:meth:`CornerClimb.run_summary` measures the climb from the run's record (``climb_*``
keys of ``summary.json``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.corner_transition import CornerTransition, TransitionTiming
from controllers.feasible import FeasibleRegion
from controllers.geometry import RobotGeometry
from controllers.interface import Action, Observation, Task
from controllers.limb import LimbBounds
from controllers.paper import PaperControllerConfig, paper_controller
from controllers.planning import segment
from controllers.references import LineReference, Reference, RetimedReference

WALL = "wall"
HOLD = 1.0  # [s] standing on the wall after the transition, before the switch


def climb_reference(start, t0: float, distance: float, speed: float) -> Reference:
    """From ``start`` (x, y, theta) at ``t0``: ``distance`` [m] along +y at ``speed``
    [m/s], the heading held; held at both ends (a line reference shifted to ``t0``)."""
    x, y, th = (float(v) for v in start)
    duration = distance / speed
    line = LineReference((x, y), (0.0, speed), heading=th, duration=duration)
    return RetimedReference(line, [t0, t0 + duration], [0.0, duration])


def climb_task(
    start,
    t0: float,
    distance: float,
    speed: float,
    geom: RobotGeometry,
    config: PaperControllerConfig,
) -> Task:
    """The climb as the paper's controller's task, from ``t0`` to the climb's end: Eq.
    16's mean stride of the feasible region (the MPC's margins), Eq. 17's periods (the
    last ends at the climb's end), boundaries on the control grid."""
    ts = config.mpc.ts
    ref = climb_reference(start, t0, distance, speed)
    until = t0 + distance / speed
    bounds = LimbBounds.from_geometry(
        geom,
        stretch_max=geom.s_hor_max - config.mpc.stretch_margin,
        yaw_margin=config.mpc.yaw_margin,
    )
    stride = FeasibleRegion.compute(geom, bounds).mean_stride
    seg = segment(ref, stride, dt=ts, until=until)
    times = t0 + np.round((np.asarray(seg.times, dtype=float) - t0) / ts) * ts
    times = np.maximum.accumulate(times)
    for j in range(1, len(times)):
        times[j] = max(times[j], times[j - 1] + ts)
    return Task(
        reference=ref,
        segmentation=seg,
        period_times=times,
        stride_length=float(stride),
        ts=ts,
        t0=t0,
        duration=until - t0,
        targets_at="end",
    )


class CornerClimb:
    """The transition, the support switch and the climb (module docstring)."""

    def __init__(
        self,
        geom: RobotGeometry | None = None,
        timing: TransitionTiming | None = None,
        config: PaperControllerConfig | None = None,
        hold: float = HOLD,
        climb: float = 1.0,
        climb_speed: float = 0.05,
    ):
        self.geom = RobotGeometry.from_params() if geom is None else geom
        self.transition = CornerTransition(self.geom, timing=timing)
        self.config = PaperControllerConfig() if config is None else config
        self.hold = float(hold)
        self.climb = float(climb)
        self.climb_speed = float(climb_speed)
        self._last: Action | None = None  # the paper controller's last action
        self.paper = paper_controller(self.geom, self.config)
        self.phase = "transition"
        self.task: Task | None = None
        self.t_switch: float | None = None  # [s] first tick in the wall frame
        self._period = 0  # the climb task's period of the last tick (period_at's hint)

    @property
    def switch_time(self) -> float:
        """[s] after the start: the transition's end plus the hold."""
        return self.transition.duration + self.hold

    def reset(self, observation, task=None) -> None:
        self.transition.reset(observation, task)
        self._last = None
        self.phase = "transition"
        self.task = None
        self.t_switch = None
        self._period = 0  # the climb task's period of the last tick (period_at's hint)

    def _climb_observation(self, obs: Observation) -> Observation:
        task = self.task
        i = task.period_at(obs.t, self._period)
        self._period = i
        g, _ = task.gamma(obs.t, i)
        return dataclasses.replace(
            obs,
            reference=task.reference.pose(obs.t),
            key_point=np.asarray(task.segmentation.poses[i + 1], dtype=float),
            period=i,
            gamma=g,
        )

    def act(self, observation: Observation) -> Action:
        t = float(observation.t)
        if self.phase == "transition":
            a = self.transition.act(observation)
            if t - self.transition.t0 < self.switch_time - 1e-9:
                return Action(q=a.q, suction=a.suction, diagnostics={"corner_phase": "transition"})
            self.phase = "switch"  # this tick's observation is still the floor's
            return Action(q=a.q, suction=a.suction, diagnostics={"support_plane": WALL})
        if self.phase == "switch":  # the first observation in the wall frame
            self.t_switch = t
            self.task = climb_task(
                observation.pose, t, self.climb, self.climb_speed, self.geom, self.config
            )
            self.phase = "climb"
            self._period = 0
            self.paper.reset(self._climb_observation(observation), self.task)
        if self.phase == "climb" and t >= self.task.period_times[-1] - 1e-9:
            self.phase = "stand"
        if self.phase == "stand":  # at the top: the last stance held, six cups on
            last = self._last
            return Action(
                q=last.q, suction=np.ones(last.suction.shape), diagnostics={"support_plane": WALL}
            )
        a = self.paper.act(self._climb_observation(observation))
        diag = dict(a.diagnostics)
        diag["support_plane"] = WALL
        self._last = a
        return dataclasses.replace(a, diagnostics=diag)

    def run_summary(self, t: np.ndarray, pose: np.ndarray, settle: float = 5.0) -> dict:
        """``climb_*`` figures of the record (``t`` (n,), measured ``pose`` (n, 3), in the
        wall frame from ``t_switch`` on): the climb's start, the height gained along +y
        of the wall, the position error against the climb reference (RMS over the whole
        climb and after ``settle`` [s] of it, the largest, the last) and the heading
        error's RMS. None where the climb never started."""
        keys = (
            "climb_start_s",
            "climb_height_gained_m",
            "climb_rms_position_error_m",
            "climb_rms_position_error_after_settle_m",
            "climb_max_position_error_m",
            "climb_final_position_error_m",
            "climb_rms_heading_error_rad",
        )
        if self.task is None or self.t_switch is None:
            return dict.fromkeys(keys)
        t = np.asarray(t, dtype=float)
        pose = np.asarray(pose, dtype=float)
        on = t >= self.t_switch - 1e-9
        if not on.any():
            return dict.fromkeys(keys)
        tc, pc = t[on], pose[on]
        ref = self.task.reference.pose(tc)
        e = np.hypot(*(pc[:, :2] - ref[:, :2]).T)
        he = np.arctan2(np.sin(pc[:, 2] - ref[:, 2]), np.cos(pc[:, 2] - ref[:, 2]))
        after = tc >= self.t_switch + settle
        rms = lambda v: float(math.sqrt(np.mean(v**2))) if len(v) else None  # noqa: E731
        return dict(
            zip(
                keys,
                (
                    float(self.t_switch),
                    float(pc[-1, 1] - pc[0, 1]),
                    rms(e),
                    rms(e[after]),
                    float(e.max()),
                    float(e[-1]),
                    rms(he),
                ),
                strict=True,
            )
        )


def make(**options) -> CornerClimb:
    """The plug-in factory (``[controller.options]``: ``hold``, ``climb``,
    ``climb_speed`` and the fields of
    :class:`controllers.corner_transition.TransitionTiming`)."""
    own = {k: options.pop(k) for k in ("hold", "climb", "climb_speed") if k in options}
    return CornerClimb(timing=TransitionTiming(**options), **own)
