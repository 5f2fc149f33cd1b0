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

Arrivals from the measured pose (``measure``: a function of the observation giving the
body's measured (distance, height, pitch) in the plan's frame; None, the default, keeps
the targets open loop). The held cups' position servos fight over the open-loop body
pose, so the cups creep and the body drifts off the plan; where the plan leaves little
room (the outside edge) that loses a cup. With ``measure``:

* at a body move's first tick every held cup's foothold becomes where the cup is (its
  face by forward kinematics of the measured joints from the measured pose, put on its
  plane) and the move starts from the measured pose: the body goes from where it is to
  the plan's end pose, the cups stay where they are;
* at a cup step's first tick the cup's path is planned again (:func:`plan_swing`) from
  the measured pose, from where the cup is to its planned target, so that it arrives
  there whatever the drift; the landed foothold is carried into the plan's frame (the
  target seen from the measured pose, put at the same place relative to the planned
  pose) so that the held targets agree with the cup until the next body move. A path
  that finds no clear candidate keeps the planned one.

The timeline is the plan's either way (the same segments and durations).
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
from controllers.cup_ik import cup_ik, leg_points_in_body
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


def _path_timing(swing, target):
    """(joint path (m, 4), path parameter of each sample 0..1 by the fastest joint's
    travel, the parameter at which the arrival begins, the fastest joint's travel [rad])
    of a cup's path."""
    q = swing.q
    dq = np.maximum(np.abs(np.diff(q, axis=0)).max(axis=1), 1e-4)
    arc = np.concatenate([[0.0], np.cumsum(dq)])
    total = float(arc[-1])
    arc /= total
    n_arrive = len(swing.parts[-1]) if target is not None else 0
    share = float(arc[len(q) - n_arrive]) if n_arrive else 1.0
    return q, arc, share, total


def _smooth(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3.0 - 2.0 * u)


#: A held foothold's slot: (index of the plan step that put the cup there, -1 for the
#: plan's start, leg 1..6). Where a cup landed is kept per slot, so a plan may give one
#: Foothold object (or equal ones) as the target of several steps.
_HoldKey = tuple[int, int]


@dataclasses.dataclass(frozen=True)
class _Segment:
    t0: float
    t1: float
    pose0: tuple[float, float, float]
    pose1: tuple[float, float, float]
    holds: tuple[Foothold | None, ...]  # during the segment (the moving leg: its source)
    keys: tuple[_HoldKey, ...]  # each hold's slot
    leg: int | None = None
    target: Foothold | None = None
    target_key: _HoldKey | None = None  # the target's slot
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
        measure=None,
    ):
        self.geom = RobotGeometry.from_params() if geom is None else geom
        self.design = TransitionDesign() if design is None else design
        self.timing = TransitionTiming() if timing is None else timing
        self.clearance = CornerClearance() if clearance is None else clearance
        if plan is None:
            plan = floor_to_wall_plan(self.geom, self.design)
        self.plan: TransitionPlan = plan
        segments, holds, keys = self._schedule()
        self.segments = tuple(segments)
        #: the footholds (each cup's, None in the air) after the plan's last step
        self.final_holds: tuple[Foothold | None, ...] = holds
        self._final_keys: tuple[_HoldKey, ...] = keys  # their slots
        self._ends = [seg.t1 for seg in self.segments]  # for the segment at a time
        self.t0 = 0.0
        #: None (open loop), or observation -> measured (distance, height, pitch) of the
        #: body in the plan's frame: each cup step is then planned from it (module
        #: docstring, "Arrivals from the measured pose").
        self.measure = measure
        self._paths: dict[float, tuple] = {}  # cup step's start -> re-planned path
        self._landed: dict[_HoldKey, tuple] = {}  # slot -> (point, normal) in the plan
        self._starts: dict[float, tuple] = {}  # body move's start -> measured start pose
        # (cup step's start, leg) -> (time after arrival, press) at the cup's first
        # contact in a "contact" arrival
        self._touched: dict[tuple[float, int], tuple[float, float]] = {}

    def _segment_at(self, t: float) -> _Segment | None:
        """The first segment that ends after ``t`` [s] (None: the plan is over)."""
        i = bisect.bisect_right(self._ends, t)
        return self.segments[i] if i < len(self.segments) else None

    @property
    def duration(self) -> float:
        """Time [s] from the first step's start to the last step's end."""
        return self.segments[-1].t1 if self.segments else 0.0

    def cup_path(self, k: int) -> np.ndarray:
        """Joint path (m, 4) [rad] of the moving cup in cup step ``k`` (an index of
        :attr:`segments`, one per plan step): from the measured pose once the step has
        started with ``measure`` (module docstring), else the planned one; a read-only
        view (writing to it raises), the player's own path unchanged."""
        seg = self.segments[k]
        if seg.leg is None:
            raise ValueError(f"step {k} ({self.plan.steps[k].label}) is a body move")
        view = self._path_of(seg)[0].view()
        view.flags.writeable = False
        return view

    def move_start(self, k: int) -> tuple[float, float, float]:
        """Pose (distance, height, pitch) [m, m, rad] body move ``k`` (an index of
        :attr:`segments`) starts from: the measured pose once the move has started with
        ``measure`` (module docstring), else the planned one."""
        seg = self.segments[k]
        if seg.leg is not None:
            raise ValueError(f"step {k} ({self.plan.steps[k].label}) is a cup step")
        return self._start_of(seg)

    def touch(self, k: int) -> tuple[float, float] | None:
        """``(time after the arrival's start [s], press [m])`` at which the arriving cup
        of cup step ``k`` (an index of :attr:`segments`) first reported contact in the
        "contact" arrival; None before it has (and with the timed arrival). The press is
        the one commanded then (``min(press, press_rate * time)``), not a measurement."""
        seg = self.segments[k]
        if seg.leg is None:
            raise ValueError(f"step {k} ({self.plan.steps[k].label}) is a body move")
        return self._touched.get((seg.t0, seg.leg))

    def _path_of(self, seg: _Segment) -> tuple:
        """(joint path, path parameter of each sample, arrival start, measured pose or
        None) of cup step ``seg``: re-planned from the measured pose, or the planned."""
        return self._paths.get(seg.t0, (seg.swing, seg.arc, seg.arrival_start, None))

    def _start_of(self, seg: _Segment) -> tuple[float, float, float]:
        return self._starts.get(seg.t0, seg.pose0)

    def _schedule(self) -> tuple[list[_Segment], tuple, tuple]:
        """(the plan's steps in time, the footholds after the last step, their slots)."""
        tm = self.timing
        az = self.plan.wall_azimuth
        holds = list(self.plan.start_holds)
        keys = [(-1, j) for j in range(1, N_LEGS + 1)]
        pose = self.plan.start_pose
        t = 0.0
        out = []
        for k, step in enumerate(self.plan.steps):
            if step.leg is None:
                a, b = np.array(pose), np.array(step.pose)
                dur = max(
                    float(np.hypot(*(b[:2] - a[:2]))) / tm.body_speed,
                    abs(b[2] - a[2]) / tm.pitch_rate,
                    0.5,
                )
                out.append(_Segment(t, t + dur, pose, step.pose, tuple(holds), tuple(keys)))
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
                q, arc, share, total = _path_timing(swing, step.target)
                swing_time = max(tm.swing_time, total / tm.joint_speed)
                dur = tm.release + swing_time + tm.settle
                out.append(
                    _Segment(
                        t,
                        t + dur,
                        pose,
                        pose,
                        tuple(holds),
                        tuple(keys),
                        step.leg,
                        step.target,
                        (k, step.leg),
                        q,
                        arc,
                        share,
                        swing_time,
                    )
                )
                holds[step.leg - 1] = step.target
                keys[step.leg - 1] = (k, step.leg)
            t = out[-1].t1
        return out, tuple(holds), tuple(keys)

    # ---- the controller interface ------------------------------------------------
    def reset(self, observation, task=None) -> None:
        """Start the plan at the first tick's time."""
        del task
        self.t0 = float(observation.t if hasattr(observation, "t") else observation["t"][0])
        self._touched, self._paths, self._landed, self._starts = {}, {}, {}, {}

    def _hold_q(self, key: _HoldKey, hold: Foothold, pose: CornerPose, press: float = 0.0):
        """Joints of leg ``key[1]`` holding ``hold`` (or where its slot ``key`` landed)
        from ``pose``, the cup ``press`` [m] inside the plane."""
        point, n = self._landed.get(key, (np.asarray(hold.point), SURFACE_NORMALS[hold.surface]))
        point = point - press * n
        foot_b = pose.axes.T @ (point - pose.centre)
        return cup_ik(foot_b, pose.axes.T @ n, key[1] - 1, self.geom).q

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
            holds, keys = self.final_holds, self._final_keys
        else:
            holds, keys = seg.holds, seg.keys
        u = (t - seg.t0) / max(seg.t1 - seg.t0, 1e-9)
        if seg.leg is None:
            lam = _smooth(u)
            start = self._start_of(seg)
            pose = tuple((1 - lam) * a + lam * b for a, b in zip(start, seg.pose1, strict=True))
        else:
            pose = seg.pose0
        cp = CornerPose(*pose, az, self.plan.edge)
        q = np.zeros((N_LEGS, 4))
        suction = np.zeros(N_LEGS)
        done = t >= seg.t1
        for j in range(1, N_LEGS + 1):
            hold, key = holds[j - 1], keys[j - 1]
            if seg.leg == j and not done:
                continue
            if done and seg.leg == j:
                hold, key = seg.target, seg.target_key
            if hold is None:
                q[j - 1] = TUCK_Q
            else:
                q[j - 1] = self._hold_q(key, hold, cp)
                suction[j - 1] = 1.0
        phase = "body" if seg.leg is None else f"leg {seg.leg}"
        if seg.leg is not None and not done:
            tm = self.timing
            dt = t - seg.t0
            path, arc, share, mcp = self._path_of(seg)
            src = seg.holds[seg.leg - 1]
            if dt < tm.release:
                frac = 0.0
            else:
                frac = _smooth((dt - tm.release) / seg.swing_time)
            i = min(int(np.searchsorted(arc, frac, side="right")) - 1, len(path) - 2)
            w = (frac - arc[i]) / max(arc[i + 1] - arc[i], 1e-12)
            qj = (1 - w) * path[i] + w * path[i + 1]
            if frac >= 1.0 and seg.target is not None:
                # Pressed on arrival, the press eased out over the settle time.
                if arrival_press is None:
                    settled = (dt - tm.release - seg.swing_time) / max(tm.settle, 1e-9)
                    arrival_press = tm.press * (1.0 - _smooth(settled))
                qj = self._hold_q(
                    seg.target_key, seg.target, cp if mcp is None else mcp, arrival_press
                )
            elif frac == 0.0 and src is not None:
                qj = self._hold_q(seg.keys[seg.leg - 1], src, cp)
            q[seg.leg - 1] = qj
            on = seg.target is not None and frac >= share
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
        if self.measure is not None:
            self._follow(t - self.t0, observation)
        q, suction, _ = self.targets(t - self.t0, press)
        return Action(q=q, suction=suction)

    def _follow(self, t: float, observation) -> None:
        """Arrivals from the measured pose: at a cup step's first tick, its path from where
        the cup is to its target, both relative to the measured body pose; at its end, the
        target's point and normal carried into the plan's frame (module docstring)."""
        for seg in self.segments:
            if seg.leg is None and seg.t0 <= t < seg.t1 and seg.t0 not in self._starts:
                self._starts[seg.t0] = self._anchor(seg, observation)
            if seg.leg is None or seg.t0 > t or seg.t0 in self._paths:
                continue
            if seg.t1 <= t:  # a step that ended before the first measurement
                self._paths[seg.t0] = (seg.swing, seg.arc, seg.arrival_start, None)
                continue
            self._paths[seg.t0] = self._replan(seg, observation)
        for seg in self.segments:
            if seg.leg is None or seg.t1 > t or seg.target is None:
                continue
            mcp = self._paths.get(seg.t0, (None,) * 4)[3]
            if mcp is not None and seg.target_key not in self._landed:
                planned = CornerPose(*seg.pose0, self.plan.wall_azimuth, self.plan.edge)
                rel = mcp.axes.T @ (np.asarray(seg.target.point) - mcp.centre)
                n_rel = mcp.axes.T @ SURFACE_NORMALS[seg.target.surface]
                self._landed[seg.target_key] = (
                    planned.centre + planned.axes @ rel,
                    planned.axes @ n_rel,
                )

    def _cup_face(self, leg: int, hold: Foothold, mcp: CornerPose, observation):
        """Where cup ``leg`` is: its face by forward kinematics of the measured joints from
        the measured body pose ``mcp``, put on ``hold``'s plane."""
        joints = np.asarray(observation.joints, dtype=float).reshape(N_LEGS, 4)[leg - 1]
        face = mcp.centre + mcp.axes @ leg_points_in_body(joints, leg - 1, self.geom)[4]
        n = SURFACE_NORMALS[hold.surface]
        return face - (face @ n - np.asarray(hold.point) @ n) * n

    def _anchor(self, seg: _Segment, observation):
        """A body move's start from the measured pose, every held cup's foothold where the
        cup is: the move then takes the body from where it is to the plan's end pose."""
        measured = self.measure(observation)
        if measured is None:
            return seg.pose0
        mcp = CornerPose(*measured, self.plan.wall_azimuth, self.plan.edge)
        for key, hold in zip(seg.keys, seg.holds, strict=True):
            if hold is not None:
                point = self._cup_face(key[1], hold, mcp, observation)
                self._landed[key] = (point, SURFACE_NORMALS[hold.surface])
        return tuple(float(v) for v in measured)

    def _replan(self, seg: _Segment, observation):
        measured = self.measure(observation)
        if measured is None:
            return (seg.swing, seg.arc, seg.arrival_start, None)
        mcp = CornerPose(*measured, self.plan.wall_azimuth, self.plan.edge)
        src = seg.holds[seg.leg - 1]
        if src is not None:
            face = self._cup_face(seg.leg, src, mcp, observation)
            src = Foothold(src.surface, tuple(float(v) for v in face))
        swing = plan_swing(seg.leg, src, seg.target, mcp, self.geom, self.clearance)
        if not swing.ok:
            return (seg.swing, seg.arc, seg.arrival_start, None)
        q, arc, share, _ = _path_timing(swing, seg.target)
        return (q, arc, share, mcp)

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
