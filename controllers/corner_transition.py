"""Joint-level controller that carries WelCH from the floor onto the wall of an inside
corner: :func:`controllers.corner_plan.floor_to_wall_plan` played out in time (or any
plan of that module given as ``plan``: :func:`controllers.corner_plan.wall_to_floor_plan`
the other way).

A plug-in of the testbed's joint level (``[controller] policy =
"controllers.corner_transition:make"``, ``level = "joint"``). It starts where the plan
starts: the body on the floor, ``approach_distance`` from the wall, the wall
``wall_azimuth`` off leg 1 (the scenario's initial pose puts it there), every joint 0.
Then, step by step:

* a body move lasts long enough for ``body_speed`` [m/s] and ``pitch_rate`` [rad/s]
  (a smoothstep in time); every held leg's joints are :func:`controllers.cup_ik.cup_ik`
  of its foothold from the planned body pose, the cup face on its plane's normal;
* a cup step: suction ramped off over ``release`` [s], then the cup's path of
  :func:`controllers.corner_plan.plan_swing` in ``swing_time`` [s] (lift-off along the
  plane's normal, travel, arrival along the new plane's normal), suction on from the
  start of the arrival (the ideal cup grips only within its adhesion distance of the
  face, so only on the plane the cup arrives at), then ``settle`` [s].

Targets are open loop in time (the body's pose follows from the held legs' joints). An
arriving cup's target lies ``press`` [m] inside its plane as it arrives, eased back to
the plane over ``settle``, so that it seals; held cups aim at the plane itself (cups
pressed into two perpendicular planes at once would squeeze the body between them and
load the other cups' suction). After the
last step the robot stands in the walk's nominal stance on the wall.
``summary``: :meth:`CornerTransition.surface_of_cups` names the plane each cup was last
put on, :attr:`CornerTransition.duration` the transition's time.
"""

from __future__ import annotations

import bisect
import dataclasses
import math

import numpy as np

from controllers.corner_plan import (
    TUCK_Q,
    Foothold,
    TransitionDesign,
    TransitionPlan,
    floor_to_wall_plan,
    plan_swing,
)
from controllers.cup_ik import cup_ik
from controllers.geometry import N_LEGS, RobotGeometry
from controllers.interface import Action
from controllers.reach import SURFACE_NORMALS, CornerClearance, CornerPose


@dataclasses.dataclass(frozen=True)
class TransitionTiming:
    """How fast the plan is played [m/s, rad/s, s, m]."""

    body_speed: float = 0.04  # [m/s] body centre's speed in a body move
    pitch_rate: float = math.radians(8.0)  # [rad/s] body's pitch rate in a body move
    release: float = 0.3  # [s] suction off before a cup lifts
    swing_time: float = 2.0  # [s] shortest time of a cup's path from lift-off to arrival
    joint_speed: float = 1.2  # [rad/s] mean speed of the fastest joint along a cup's path
    settle: float = 0.4  # [s] after a cup arrives, before the next step
    press: float = 0.002  # [m] an arriving cup's target lies this far inside its plane
    #: "timed": every arriving cup is pressed ``press`` and eased back over ``settle``;
    #: "contact": the press grows at ``press_rate`` from the plane until the cup's own
    #: contact flag reports (at most ``press``), then eases back from there over what is
    #: left of ``settle``: a cup that touches early is not pushed further.
    arrival: str = "timed"
    press_rate: float = 0.01  # [m/s] growth of the press in the "contact" arrival

    def __post_init__(self):
        if self.arrival not in ("timed", "contact"):
            raise ValueError(f"arrival = {self.arrival!r}: allowed 'timed' or 'contact'")


def _smooth(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


@dataclasses.dataclass(frozen=True)
class _Segment:
    t0: float
    t1: float
    pose0: tuple[float, float, float]
    pose1: tuple[float, float, float]
    holds: tuple[Foothold | None, ...]  # during the segment (the moving leg: its source)
    leg: int | None = None
    target: Foothold | None = None
    swing: np.ndarray | None = None  # (m, 4) joint path of the moving leg
    arc: np.ndarray | None = None  # (m,) [-] path parameter of each sample, 0 to 1
    arrival_start: float = 1.0  # [-] path parameter at which the arrival begins
    swing_time: float = 0.0  # [s]


class CornerTransition:
    """The plan in time (module docstring); ``act`` depends only on the tick's time."""

    def __init__(
        self,
        geom: RobotGeometry | None = None,
        design: TransitionDesign | None = None,
        timing: TransitionTiming | None = None,
        clearance: CornerClearance | None = None,
        plan: TransitionPlan | None = None,
    ):
        self.geom = RobotGeometry.from_params() if geom is None else geom
        self.design = TransitionDesign() if design is None else design
        self.timing = TransitionTiming() if timing is None else timing
        self.clearance = CornerClearance() if clearance is None else clearance
        if plan is None:
            plan = floor_to_wall_plan(self.geom, self.design)
        self.plan: TransitionPlan = plan
        self.segments = tuple(self._schedule())
        self._ends = [seg.t1 for seg in self.segments]  # for the segment at a time
        self.t0 = 0.0

    def _segment_at(self, t: float) -> _Segment | None:
        """The first segment that ends after ``t`` [s] (None: the plan is over)."""
        i = bisect.bisect_right(self._ends, t)
        return self.segments[i] if i < len(self.segments) else None

    @property
    def duration(self) -> float:
        """Time [s] from the first step's start to the last step's end."""
        return self.segments[-1].t1 if self.segments else 0.0

    def _schedule(self) -> list[_Segment]:
        tm = self.timing
        az = self.plan.wall_azimuth
        holds = list(self.plan.start_holds)
        pose = self.plan.start_pose
        t = 0.0
        out = []
        for step in self.plan.steps:
            if step.leg is None:
                a, b = np.array(pose), np.array(step.pose)
                dur = max(
                    float(np.hypot(*(b[:2] - a[:2]))) / tm.body_speed,
                    abs(b[2] - a[2]) / tm.pitch_rate,
                    0.5,
                )
                out.append(_Segment(t, t + dur, pose, step.pose, tuple(holds)))
                pose = step.pose
            else:
                cp = CornerPose(*pose, az, self.plan.edge)
                src = holds[step.leg - 1]
                swing = plan_swing(step.leg, src, step.target, cp, self.geom, self.clearance)
                if not swing.ok:
                    raise ValueError(
                        f"controllers/corner_transition.py: {step.label}: no clear cup path "
                        f"({swing.reason})"
                    )
                q = swing.q
                # Time along the path by the fastest joint's travel.
                dq = np.maximum(np.abs(np.diff(q, axis=0)).max(axis=1), 1e-4)
                arc = np.concatenate([[0.0], np.cumsum(dq)])
                total = float(arc[-1])
                arc /= total
                n_arrive = len(swing.parts[-1]) if step.target is not None else 0
                share = float(arc[len(q) - n_arrive]) if n_arrive else 1.0
                swing_time = max(tm.swing_time, total / tm.joint_speed)
                dur = tm.release + swing_time + tm.settle
                out.append(
                    _Segment(
                        t,
                        t + dur,
                        pose,
                        pose,
                        tuple(holds),
                        step.leg,
                        step.target,
                        q,
                        arc,
                        share,
                        swing_time,
                    )
                )
                holds[step.leg - 1] = step.target
            t = out[-1].t1
        self.final_holds = tuple(holds)
        return out

    # ---- the controller interface ------------------------------------------------
    def reset(self, observation, task=None) -> None:
        """Start the plan at the first tick's time."""
        del task
        self.t0 = float(observation.t if hasattr(observation, "t") else observation["t"][0])
        self._touched = {}  # (segment start, leg) -> (time after arrival, press) at touch

    def _hold_q(self, leg: int, hold: Foothold, pose: CornerPose, press: float = 0.0):
        n = SURFACE_NORMALS[hold.surface]
        point = np.asarray(hold.point) - press * n
        foot_b = pose.axes.T @ (point - pose.centre)
        return cup_ik(foot_b, pose.axes.T @ n, leg - 1, self.geom).q

    def targets(
        self, t: float, arrival_press: float | None = None
    ) -> tuple[np.ndarray, np.ndarray, str]:
        """Joint targets (6, 4) [rad], suction (6,) and the step's phase at time ``t``
        [s] after the start; ``arrival_press`` [m], when given, replaces the timed press
        of a cup that has arrived and settles."""
        az = self.plan.wall_azimuth
        seg = self._segment_at(t)
        if seg is None:
            seg = self.segments[-1]
            t = seg.t1
            holds = self.final_holds
        else:
            holds = seg.holds
        u = (t - seg.t0) / max(seg.t1 - seg.t0, 1e-9)
        if seg.leg is None:
            lam = _smooth(u)
            pose = tuple((1 - lam) * a + lam * b for a, b in zip(seg.pose0, seg.pose1, strict=True))
        else:
            pose = seg.pose0
        cp = CornerPose(*pose, az, self.plan.edge)
        q = np.zeros((N_LEGS, 4))
        suction = np.zeros(N_LEGS)
        done = t >= seg.t1
        for j in range(1, N_LEGS + 1):
            hold = holds[j - 1]
            if seg.leg == j and not done:
                continue
            if done and seg.leg == j:
                hold = seg.target
            if hold is None:
                q[j - 1] = TUCK_Q
            else:
                q[j - 1] = self._hold_q(j, hold, cp)
                suction[j - 1] = 1.0
        phase = "body" if seg.leg is None else f"leg {seg.leg}"
        if seg.leg is not None and not done:
            tm = self.timing
            dt = t - seg.t0
            path = seg.swing
            src = seg.holds[seg.leg - 1]
            if dt < tm.release:
                frac = 0.0
            else:
                frac = _smooth((dt - tm.release) / seg.swing_time)
            i = min(int(np.searchsorted(seg.arc, frac, side="right")) - 1, len(path) - 2)
            w = (frac - seg.arc[i]) / max(seg.arc[i + 1] - seg.arc[i], 1e-12)
            qj = (1 - w) * path[i] + w * path[i + 1]
            if frac >= 1.0 and seg.target is not None:
                # Pressed on arrival, the press eased out over the settle time.
                if arrival_press is None:
                    settled = (dt - tm.release - seg.swing_time) / max(tm.settle, 1e-9)
                    arrival_press = tm.press * (1.0 - _smooth(settled))
                qj = self._hold_q(seg.leg, seg.target, cp, arrival_press)
            elif frac == 0.0 and src is not None:
                qj = self._hold_q(seg.leg, src, cp)
            q[seg.leg - 1] = qj
            on = seg.target is not None and frac >= seg.arrival_start
            # A held cup lets go gradually over the release time (its load passes to
            # the other cups), an arriving one grips at once.
            letting_go = 1.0 - dt / tm.release if (src is not None and dt < tm.release) else 0.0
            suction[seg.leg - 1] = 1.0 if on else letting_go
        return q, suction, phase

    def act(self, observation) -> Action:
        t = float(observation.t if hasattr(observation, "t") else observation["t"][0])
        press = None
        if self.timing.arrival == "contact":
            cups = observation.cups if hasattr(observation, "cups") else observation["cups"]
            press = self._contact_press(t - self.t0, cups)
        q, suction, _ = self.targets(t - self.t0, press)
        return Action(q=q, suction=suction)

    def _contact_press(self, t: float, cups) -> float | None:
        """The "contact" arrival's press [m] at ``t`` [s] after the start (None outside an
        arrival's settle): growing from the plane until the arriving cup's contact flag
        first reports, then eased back from that depth over the rest of the settle."""
        seg = self._segment_at(t)
        if seg is None or seg.leg is None or seg.target is None:
            return None
        tm = self.timing
        tau = t - seg.t0 - tm.release - seg.swing_time  # [s] since the arrival
        if tau < -1e-9:
            return None
        tau = max(tau, 0.0)
        key = (seg.t0, seg.leg)
        if key not in self._touched and float(cups[seg.leg - 1]) > 0.5:
            self._touched[key] = (tau, min(tm.press, tm.press_rate * tau))
        if key not in self._touched:
            return min(tm.press, tm.press_rate * tau)
        tau_c, depth = self._touched[key]
        return depth * (1.0 - _smooth((tau - tau_c) / max(tm.settle - tau_c, 1e-9)))

    def surface_of_cups(self, t: float) -> tuple[str | None, ...]:
        """Plane each cup holds (None: in the air or moving) at time ``t`` [s] after the
        start, as planned."""
        seg = self._segment_at(t)
        if seg is None:
            return tuple(h.surface if h else None for h in self.final_holds)
        return tuple(
            None if (j == seg.leg or h is None) else h.surface for j, h in enumerate(seg.holds, 1)
        )


def make(**options) -> CornerTransition:
    """The plug-in factory (``[controller.options]``: the fields of
    :class:`TransitionTiming`)."""
    return CornerTransition(timing=TransitionTiming(**options))
