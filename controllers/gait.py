"""Gait generator: stride -> foot targets, joint targets (IK) and cup commands.

Any rhythmic pattern of :mod:`controllers.gait_pattern` (tripod, ripple, wave, custom):
legs that lift off at the same phase form a group, group k lifts off at ``a_k T`` and
touches down at ``d_k T``, and everything below said of tripod A (lifts at 0, lands at
T/2) and tripod B (lifts at T/2, lands at T) holds for each group with its own
``a_k``, ``d_k``: its lift-off foothold is latched when it lifts, it lands on p0 at the
end pose, seen from the planned body at ``d_k``, and its cups follow the same rule. The
tripod (the default) is the paper's gait and is computed with exactly the arithmetic of
the tripod-only generator this replaces (the shipped scenarios' outputs are identical).

Walking rule (Sec. 3.1, duty cycle 0.5). A stride period ``[t0, t0 + T)`` starts in the
body frame Sigma_{i-1} at ``start_pose`` (support-plane coordinates x, y, theta). The
planned body follows the nominal model Eq. 3 with Gamma_B of
:func:`controllers.stride.gamma_b`, integrated exactly along the strides applied so far
(a constant stride moves it on a straight line), so a stride change alters the body's
velocity, never its position; for a stride constant over the period this is Eq. 1-2.
The kinematic plant integrates the same Eq. 3, so in kinematic mode plan and body agree.
Predicted poses (touch-down, end of period) continue the plan with the current stride.
In the first
half tripod A (legs 1, 3, 5; :data:`controllers.geometry.TRIPOD_A`) swings from its
lift-off foothold to its end foothold while tripod B stands; in the second half B swings
and A stands where it landed. The end foothold of a leg is its nominal foot p0 placed at
the end body pose ``compose(start_pose, pose_in_period(u, 1))`` and is recomputed from the
current stride u at every call, so a swing foot follows stride updates; a stance foot is
latched in the plane at touch-down and never moves because u changed. At the start and
end of every period all feet are at p0 relative to the (planned) body, so at the
semi-period the configuration is exactly the one of Eq. 8 (swing tripod at its end
foothold, stance tripod at its start foothold); with the body moving, the constraints of
Eq. 10-11 evaluated there are what :mod:`controllers.limb` and the MPC use.

Swing foot (``swing_profile = "cycloid"``): with the swing phase ``s`` in [0, 1],
``Gamma_F(s) = s - sin(2 pi s) / (2 pi)`` horizontally and a lift
``lift_height (1 - cos(2 pi s)) / 2`` vertically; both have zero rate at lift-off and
touch-down. Where the horizontal interpolation is carried out (``swing_frame``):

* ``"body"`` (default): in the moving body frame, between the lift-off foothold seen
  from the body at lift-off and the end foothold seen from the planned body at
  touch-down (T/2 for A, T for B). In the body frame the foot then moves on the straight
  segment between two configurations the limb constraints cover (p0 and the
  semi-period foothold), starting and stopping with zero velocity *relative to the
  body*. The horizontal stretch and the yaw of a segment are extreme at its ends, and
  lifting the foot by less than L3 shortens the joint-2-to-ankle distance, so a stride
  that satisfies Eq. 10-11 keeps joints 1 and 3 in range during the swing as well. In
  the plane the foot leaves and lands with the body's velocity at the foot (it is
  released ``suction_lead`` before). The body that carries the swing is the one the IK
  uses: the planned body (``body_pose=None``), where the foot lands exactly on its end
  foothold, or the caller's pose (the kinematic plant's integrated pose), where it
  lands at the same body-frame position under that pose and is latched there, so a
  body that drifts off the plan never drags a swing leg out of its range.
* ``"world"``: in the support plane, ``lift-off + Gamma_F(s) (end - lift-off)``, so the
  foot leaves and lands with zero velocity in the plane. Because the body keeps moving
  (Gamma_B is linear), the foot relative to the body then overshoots the semi-period
  foothold just before touch-down (and the lift-off foothold just after lift-off) by up
  to ``max_s (Gamma_F(s) - s/2 - 1/2) S_l ~ 0.0545 S_l`` while it is hardly lifted: a stride
  at the stretch or yaw bound of Eq. 10-11 then drives joint 3 (or 1) beyond its range,
  by an amount no lift height removes (the lift is second order in time, the overshoot
  first order). Provided for comparison; see ``tests/controllers/test_gait.py``.

Lift height: in ``"body"`` frame, over the strides of the paper's references, the joint
limit a growing lift reaches first is the lower limit of joint 3 (a raised ankle close to
joint 2 folds the knee); over the nominal foot p0 itself it is joint 2 at pi/2, at
:func:`max_lift_height` (0.2543 m, the scenario's bound on ``lift_height``). At the default
0.03 m every joint stays in range for all strides feasible under Eq. 10-11 with
``S_l <= 0.3 m`` and ``|S_z| <= 0.8 rad`` (checked by the tests over whole periods).

Short swings (``lift_speed``): a swing lasts ``T_sw = (1 - beta) T`` (T/2 for the tripod,
T/6 for the wave gait) and its cosine lift moves the foot target normal to the surface
at up to ``pi h / T_sw``. At the paper's speeds a wave swing lasts 0.04-0.15 s, so a 3 cm
lift asks for up to 2.4 m/s; the servos, at their torque limits through such swings,
land the cup at up to 2.8 m/s on the glass (the tripod's land below 0.3 m/s), and cups
bounced off it. The lift of a swing is therefore ``min(lift_height, lift_speed T_sw /
pi)``: the target's normal speed never exceeds ``lift_speed``. The default 0.4 m/s lies
just above the tripod's 0.38 m/s at the paper's shortest period (T_sp = 0.5 s), so the
tripod keeps its full lift there (its outputs are unchanged); ``inf`` switches the bound
off. Measured on ``wall_wave``: landing speeds at first contact at most 0.8 m/s instead
of 2.8 m/s, 0 cup detachments over the 50 s (docs/gaits.md). A lower lift is never the
limit of a joint range (see "Lift height").

What the paper's limb constraints (Eq. 8-11 at the semi-period) do not cover once the
stride changes during a period: tripod A in the second half stands on the foothold it
landed on with the stride at T/2, and tripod B in the first half on footholds latched
before; neither is where Eq. 8 puts it after a change. :meth:`TripodGait.limb_state`
exports the planned body and the latched footholds, and
:class:`controllers.limb.PeriodLimbKernel` evaluates the same stretch and yaw functions
on the configurations still ahead (the MPC takes it per step). Out-of-range targets
are reported by the IK flags, never hidden.

Suction (per cup, in [0, 1]): 1 in stance, 0 from ``suction_lead`` before a lift-off,
1 again from ``suction_engage`` before touch-down (the cup is then within a millimetre
or two of the surface, inside the adhesion reach of the model, so it is pulled onto the
surface as it lands). Tripod A lifts off at every period start (the next one predicted
at ``t0 + T``), tripod B at ``t0 + T/2``. With duty cycle 0.5 one tripod lands exactly
when the other lifts off; ``suction_engage > suction_lead`` (enforced) makes the
landing tripod hold before the other lets go, so three cups always hold — what keeps
the robot on a wall.

Period boundaries: :meth:`TripodGait.start_period` re-expresses the footholds so that
each foot keeps its position relative to the frame the IK used. When the IK ran on the
planned body (``body_pose=None``, the physics plant), that frame jumps from the old
plan's end pose to the new start pose, and the footholds are moved with it:
``foot_new = compose(new_start, relative_pose(old_plan_end, foot_old))``, so joint
targets are continuous. When the caller passed its own body pose (the kinematic plant's
integrated pose, the same pose that starts the next period), the footholds stay where
they are in the plane, which is what keeps the body-frame targets continuous there.

Measured surface (``step(..., surface_in_body=(n, h))``, the physics plant). The plan puts
every foot on the nominal surface ``z = -height`` of the body frame. A real body sags
and tilts under load (on a wall the gravity moment tips it about the lowest cups), so a
swing foot sent to the nominal surface can stop millimetres short of the glass, outside
the cup's suction reach. Given the measured surface ``n . p + h = 0`` in body
coordinates, a foot at ``(x, y)`` reaches it at ``z_m = -(h + n_x x + n_y y) / n_z``; the
normal shift ``z_m + height`` is blended into the swing foot with the horizontal swing
profile ``Gamma_F(s)`` (0 at lift-off, 1 at touch-down), so the foot lands on the
measured surface. With ``surface_legs = "swing"`` (default) stance feet keep the
nominal height, so the stance legs push the body back to it; at touch-down the target
of the landed foot steps by the shift (a few millimetres: the cup is on the glass and
the step is a short preload or release). A cup that is still sealing is pulled off the
glass by a release step (on the wall, 3.3 mm with its vacuum at a quarter), so
``landing_hold`` keeps a landed foot on the measured surface until its cup holds and
returns it over as long again; runs with vacuum cups set it to the cups' hold time
(:func:`welch_sim.vacuum.hold_time`), ideal cups to 0 (the step). Returning it
gradually over the whole stance instead moves stance feet off the configurations the
limb constraints checked, and on the wall drove joints out of range at the stretch
bound. ``"all"`` keeps stance feet
on the measured surface. The horizontal
targets, which drive the body, stay those of the plan; ``feet_world`` stays nominal.
``press_depth`` is applied on top (targets that far into the surface).

Phase codes: :data:`STANCE` = 0, :data:`SWING` = 1.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from controllers.exceptions import KeyedError
from controllers.frames import express, express_xy, place, place_xy, relative_pose3
from controllers.gait_pattern import NAMED_GAITS, GaitPattern, GaitPatternError, make_pattern
from controllers.geometry import N_LEGS, RobotGeometry
from controllers.ik import IkResult, leg_ik
from controllers.limb import GaitState, PeriodState
from controllers.messages import not_one_of
from controllers.stride import gamma_b

STANCE = 0
SWING = 1

SWING_PROFILES = ("cycloid",)
SWING_FRAMES = ("body", "world")
SURFACE_LEGS = ("swing", "all")


class GaitError(KeyedError):
    """The gait was configured or driven in a way it cannot honour."""


def swing_profile(s):
    """Cycloid swing profile: horizontal Gamma_F(s) and vertical lift fraction.

    Args:
        s: swing phase in [0, 1] (clipped), any shape.

    Returns:
        ``(gamma_f, lift)``: ``s - sin(2 pi s)/(2 pi)`` and ``(1 - cos(2 pi s))/2``, both
        in [0, 1] with zero derivative at s = 0 and s = 1.
    """
    if isinstance(s, float):  # one instant (the gait's step): the same with math
        s = min(max(s, 0.0), 1.0)
        w = 2.0 * math.pi * s
        return s - math.sin(w) / (2.0 * math.pi), 0.5 * (1.0 - math.cos(w))
    s = np.clip(np.asarray(s, dtype=float), 0.0, 1.0)
    w = 2.0 * np.pi * s
    return s - np.sin(w) / (2.0 * np.pi), 0.5 * (1.0 - np.cos(w))


@functools.lru_cache(maxsize=16)  # a scan of about 260 IK calls, the same for a geometry
def max_lift_height(geom: RobotGeometry, step: float = 1e-3, tol: float = 1e-7) -> float:
    """[m] The highest lift of the nominal foot p0, along the support normal, at which
    its leg's IK keeps all four joints in range: the sanity bound of ``lift_height``.

    A swing reaches its full lift at mid-swing, near p0 in the body frame, so a lift
    above this one cannot be walked whatever the stride (for the shipped robot 0.2543 m,
    where joint 2 reaches its upper limit pi/2). A lift below it can still take joint 3
    below its range at the ends of a long stride (module docstring, "Lift height"):
    the monitor counts that. Found by scanning the lift in ``step`` s from 0 to the
    first one out of range and bisecting to ``tol``.
    """
    p0 = np.asarray(geom.nominal_foot_in_body, dtype=float)

    def in_range(h: float) -> bool:
        p = p0.copy()
        p[:, 2] += h
        return bool(leg_ik(p, geom).ok.all())

    if not in_range(0.0):
        return 0.0
    top = 2.0 * geom.l3 + geom.l2 + geom.l4  # the foot beyond the leg's reach
    lo = 0.0
    while lo < top and in_range(lo + step):
        lo += step
    hi = lo + step
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if in_range(mid) else (lo, mid)
    return lo


@dataclasses.dataclass(frozen=True)
class GaitConfig:
    """Tripod gait settings (see the module docstring for each choice)."""

    lift_height: float = 0.03  # [m] peak swing-foot height above the support
    # [m/s] fastest vertical swing-foot target: a swing of T_sw seconds lifts by
    # min(lift_height, lift_speed T_sw / pi) (module docstring, "Short swings"); inf: none
    lift_speed: float = 0.4
    suction_lead: float = 0.01  # [s] cups released this long before lift-off
    suction_engage: float = 0.03  # [s] cups switched on this long before touch-down
    press_depth: float = 0.0  # [m] stance feet commanded this far into the surface
    swing_profile: str = "cycloid"  # Gamma_F and lift shape: "cycloid"
    swing_frame: str = "body"  # [-] horizontal swing interpolation: "body" | "world"
    surface_legs: str = "swing"  # [-] feet a measured surface moves: "swing" | "all"
    # [s] a landed foot stays on the measured surface this long after touch-down, then
    # returns to the nominal one over as long again (cups that take time to seal); None =
    # 0 here, the cups' own hold time in a run (welch_sim.runner.with_landing_hold)
    landing_hold: float | None = None
    type: str = "tripod"  # [-] "tripod" | "ripple" | "wave" | "custom" (gait_pattern.py)
    duty: float | None = None  # [-] duty factor beta of a custom gait, in (0, 1)
    offsets: tuple[float, float, float, float, float, float] | None = None  # [-] lift-off
    # phases a_j of a custom gait, in [0, duty]
    # gait switches ((at [s], type), ...), at increasing times: the shipped pattern
    # ``type`` from the first stride period that starts at or after ``at``
    switch: tuple[tuple[float, str], ...] = ()

    def __post_init__(self):
        # Messages as a scenario's: "gait.<key>: <rule>, got <value>" (the [gait] table).
        src = "gait"
        try:
            pattern = make_pattern(self.type, self.duty, self.offsets, where=src)
        except GaitPatternError as exc:
            raise GaitError(str(exc), key=exc.key, rule=exc.rule) from None
        object.__setattr__(self, "_pattern", pattern)
        last = -math.inf
        for k, entry in enumerate(self.switch):
            at, kind = entry
            if not (math.isfinite(at) and at > last and at >= 0.0):
                raise GaitError.of(
                    f"{src}.switch[{k}].at",
                    f"must be finite, >= 0 and after the previous switch ({last!r} s), got {at!r}",
                )
            if kind not in NAMED_GAITS:
                raise GaitError.of(f"{src}.switch[{k}].type", not_one_of(kind, NAMED_GAITS))
            last = at
        if not (math.isfinite(self.lift_height) and self.lift_height >= 0.0):
            raise GaitError.of(
                f"{src}.lift_height", f"must be in [0, inf) m, got {self.lift_height!r}"
            )
        if not (self.lift_speed > 0.0):  # inf allowed: no bound (a fixed lift)
            raise GaitError.of(
                f"{src}.lift_speed", f"must be in (0, inf] m/s, got {self.lift_speed!r}"
            )
        if not (math.isfinite(self.suction_lead) and self.suction_lead >= 0.0):
            raise GaitError.of(
                f"{src}.suction_lead", f"must be in [0, T/2) s, got {self.suction_lead!r}"
            )
        if not (math.isfinite(self.suction_engage) and self.suction_engage > self.suction_lead):
            raise GaitError.of(
                f"{src}.suction_engage",
                f"must be in (suction_lead = {self.suction_lead!r}, T/2) "
                f"s, got {self.suction_engage!r}",
            )
        for key, allowed in (
            ("swing_profile", SWING_PROFILES),
            ("swing_frame", SWING_FRAMES),
            ("surface_legs", SURFACE_LEGS),
        ):
            if getattr(self, key) not in allowed:
                raise GaitError.of(f"{src}.{key}", not_one_of(getattr(self, key), allowed))
        if not (math.isfinite(self.press_depth) and self.press_depth >= 0.0):
            raise GaitError.of(
                f"{src}.press_depth", f"must be in [0, inf) m, got {self.press_depth!r}"
            )
        hold = self.landing_hold
        if hold is not None and not (math.isfinite(hold) and hold >= 0.0):
            raise GaitError.of(f"{src}.landing_hold", f"must be in [0, inf) s, got {hold!r}")

    @property
    def pattern(self) -> GaitPattern:
        """The gait pattern of ``type`` (and ``duty``, ``offsets`` when custom)."""
        return self._pattern  # set in __post_init__

    def pattern_at(self, t_start: float) -> GaitPattern:
        """The pattern of a stride period that starts at ``t_start`` [s] (``switch``)."""
        out = self._pattern
        for at, kind in self.switch:
            if t_start >= at - 1e-9:
                out = make_pattern(kind)
        return out

    @property
    def patterns(self) -> tuple[GaitPattern, ...]:
        """Every pattern a run may use (the first, then those of ``switch``)."""
        out = [self._pattern]
        for _, kind in self.switch:
            pat = make_pattern(kind)
            if pat not in out:
                out.append(pat)
        return tuple(out)


@dataclasses.dataclass(frozen=True)
class GaitCommand:
    """What the gait asks of the robot at one instant."""

    q: np.ndarray  # (6, 4) [rad] joint targets from IK (not clamped)
    suction: np.ndarray  # (6,) cup commands in [0, 1]
    phase: np.ndarray  # (6,) int: STANCE = 0, SWING = 1
    feet_world: np.ndarray  # (6, 3) [m] foot targets in the support plane (z above it)
    body_pose: np.ndarray  # (3,) [m, m, rad] body pose the IK used
    ik: IkResult


class Gait:
    """Rhythmic gait with latched stance footholds; call :meth:`start_period`, then :meth:`step`.

    The pattern (:mod:`controllers.gait_pattern`) is ``config.pattern`` (the paper's
    tripod by default); :meth:`start_period` can switch it at a period boundary, where
    every foot stands at p0. Legs lifting off at the same phase form a group; group k
    lifts at ``a_k T`` and lands at ``d_k T`` (tripod: A at 0 and T/2, B at T/2 and T).

    Args:
        geom: robot geometry.
        config: gait settings.
    """

    def __init__(self, geom: RobotGeometry, config: GaitConfig | None = None):
        self.geom = geom
        self.config = config if config is not None else GaitConfig()
        self._p0 = np.ascontiguousarray(geom.nominal_foot_in_body[:, :2])
        self._set_pattern(self.config.pattern)
        self._footholds = None  # (6, 2) latched footholds in the plane [m]
        self._t0 = 0.0
        self._period = 1.0
        self._start = np.zeros(3)
        self._lo_rel = np.zeros((N_LEGS, 2))  # [m] lift-off footholds in the body frame
        self._u_last = np.zeros(3)
        self._plan_pose = np.zeros(3)  # planned body pose (plane) at Gamma_B = _plan_gamma
        self._plan_gamma = 0.0
        self._fresh = True
        self._planned_ik = True  # whether the last step ran the IK on the planned body

    def _set_pattern(self, pattern: GaitPattern) -> None:
        self.pattern = pattern
        self._groups = tuple((np.array(legs), a, d) for legs, a, d in pattern.groups)
        self._group_p0 = tuple(self._p0[idx] for idx, _, _ in self._groups)  # (n_k, 2) each
        self._group_legs = tuple(idx.tolist() for idx, _, _ in self._groups)
        self._leg_group = np.zeros(N_LEGS, dtype=int)
        for k, (idx, _, _) in enumerate(self._groups):
            self._leg_group[idx] = k
        self._landed = [False] * len(self._groups)  # group k touched down (this period)
        self._lifted = [False] * len(self._groups)  # group k lifted off (this period)

    # ---- period bookkeeping ------------------------------------------------------
    @property
    def footholds(self) -> np.ndarray:
        """Latched footholds in the plane (stance feet, and swing feet's lift-off) [m]."""
        if self._footholds is None:
            raise GaitError("controllers/gait.py: footholds requested before start_period")
        return self._footholds.copy()

    def start_period(self, t0, period, start_pose, pattern: GaitPattern | None = None) -> None:
        """Begin stride period ``[t0, t0 + period)`` from the body pose ``start_pose``.

        The first call puts every foot at p0 under ``start_pose``. Later calls land any
        foot still in the air at its end foothold (with the last stride seen) and
        re-express the footholds for the new start pose (module docstring). ``pattern``
        switches the gait from this period on (every foot stands at p0 here).

        Raises:
            GaitError: the swing ``(1 - duty) period`` not longer than ``suction_engage``.
        """
        t0 = float(t0)
        period = float(period)
        lead = max(self.config.suction_lead, self.config.suction_engage)
        new = self.pattern if pattern is None else pattern
        swing = 1.0 - new.duty
        if not (math.isfinite(period) and period * swing > lead and period > 0.0):
            raise GaitError(
                f"controllers/gait.py: period = {period!r} s, allowed > suction_engage / "
                f"(1 - duty) = {lead / swing!r} s"
            )
        start = np.asarray(start_pose, dtype=float).reshape(3).copy()
        if not np.all(np.isfinite(start)) or not math.isfinite(t0):
            raise GaitError("controllers/gait.py: start_period got a non-finite t0 or start pose")
        if self._footholds is None:
            self._footholds = place(start, self._p0.copy())
        else:
            # Land whatever is still in the air (the period ended between two calls).
            if self._planned_ik or self.config.swing_frame == "world":
                self._switch(self._period)
            else:
                for k, (idx, _, _) in enumerate(self._groups):
                    if not self._landed[k]:
                        self._footholds[idx] = place(start, self._td_rel(k, self._u_last))
            if self._planned_ik:
                old_end = self._predict(self._u_last, 1.0)
                self._footholds = place(start, express(old_end, self._footholds))
        if new is not self.pattern:
            self._set_pattern(new)
        self._t0 = t0
        self._period = period
        self._start = start
        self._landed = [False] * len(self._groups)
        self._lifted = [False] * len(self._groups)
        self._plan_pose = start.copy()
        self._plan_gamma = 0.0
        self._fresh = True  # no step yet in this period: its first stride counts from t0

    # ---- plan ----------------------------------------------------------------------
    def _predict(self, u, gamma) -> np.ndarray:
        """Planned body pose at ``gamma`` if the stride stays ``u`` from the last update.

        Eq. 3 with a constant stride moves the body on a straight line (its direction
        ``Theta - Gamma_B S_z + Psi`` is constant), so the prediction is exact:
        ``b + (gamma - gamma_b) [S_l cos(phi), S_l sin(phi), S_z]``.
        """
        return np.array(self._pose(u, gamma))

    def _pose(self, u, gamma) -> tuple[float, float, float]:
        """:meth:`_predict` as a tuple of floats (``u`` a float array (3,))."""
        s_l, psi, s_z = u.tolist()
        b0, b1, b2 = self._plan_pose.tolist()
        dg = float(gamma) - self._plan_gamma
        phi = b2 - self._plan_gamma * s_z + psi
        return (b0 + dg * s_l * math.cos(phi), b1 + dg * s_l * math.sin(phi), b2 + dg * s_z)

    def _advance_plan(self, gamma) -> None:
        """Move the plan to ``gamma`` with the stride in force since the last call.

        Time normally only increases; a call for an earlier instant moves the plan back
        along the last stride (exact when the stride did not change in between).
        """
        if gamma != self._plan_gamma:
            self._plan_pose = np.array(self._pose(self._u_last, gamma))
            self._plan_gamma = float(gamma)

    def commit(self, t, u) -> None:
        """Make ``u`` the stride in force from ``t`` on, without computing targets.

        What :meth:`step` does first for the planned body: the plan moves to ``t`` with
        the stride in force so far (groups lifting and landing on the way), then ``u``
        takes over. A caller that asks for a later instant next (the physics plant asks
        for the end of the tick) calls this at the tick start, so that the plan moves
        over the tick with the tick's stride.
        """
        if self._footholds is None:
            raise GaitError("controllers/gait.py: commit called before start_period")
        u = np.asarray(u, dtype=float).reshape(3)
        tau = float(t) - self._t0
        self._take_stride(tau, u, switch=True)

    def _take_stride(self, tau, u, switch: bool) -> None:
        """Move the plan to ``tau`` with the stride in force so far (lifting and landing
        groups on the way when ``switch``), then make ``u`` the stride in force."""
        if self._fresh:  # the period's first stride counts from its start
            self._u_last = u
            self._fresh = False
        if switch:
            self._switch(tau)
        g, _ = gamma_b(tau, self._period)
        self._advance_plan(float(g))
        self._u_last = u

    @property
    def period_start(self) -> float:
        """Start time t0 of the current stride period [s]."""
        return self._t0

    def planned_body_pose(self, t, u) -> np.ndarray:
        """Planned body pose at time ``t``: Eq. 3 integrated exactly along the strides of
        the calls so far, continued with stride ``u`` from the last call; for a stride
        constant over the period this is Eq. 1-2."""
        g, _ = gamma_b(float(t) - self._t0, self._period)
        return self._predict(np.asarray(u, dtype=float).reshape(3), float(g))

    def _state_at(self, t):
        """Gamma_B, planned body (3 floats), footholds (plane) and per-group lifted/landed
        flags at ``t``, with the groups that lift or land by ``t`` (still to be switched
        by the next step) already switched as :meth:`_switch` will switch them. The
        footholds are the gait's own array unless a group lands (then a copy): callers
        only read them."""
        if self._footholds is None:
            raise GaitError("controllers/gait.py: limb_state requested before start_period")
        tau = float(t) - self._t0
        g, _ = gamma_b(tau, self._period)
        body = self._pose(self._u_last, float(g))  # planned_body_pose(t, self._u_last)
        footholds = self._footholds
        lifted, landed = [], []
        end = None
        for k, (idx, a, d) in enumerate(self._groups):
            lifted.append(self._lifted[k] or tau >= a * self._period)
            if tau >= d * self._period and not self._landed[k]:  # lands then (_switch)
                if end is None:
                    end = self._pose(self._u_last, 1.0)
                    footholds = footholds.copy()
                footholds[idx] = place(end, self._group_p0[k])
                landed.append(True)
            else:
                landed.append(self._landed[k])
        return tau, float(g), body, footholds, lifted, landed

    def _per_leg(self, flags) -> np.ndarray:
        """Per-group flags as a (6,) bool array over the legs."""
        out = np.zeros(N_LEGS, dtype=bool)
        for (idx, _, _), flag in zip(self._groups, flags, strict=True):
            out[idx] = flag
        return out

    def limb_state(self, t) -> PeriodState:
        """Where the tripod gait stands at ``t`` for :class:`controllers.limb.PeriodLimbKernel`.

        The planned body pose and the latched footholds in the period's start frame
        (tripod pattern only; :meth:`gait_state` serves any pattern).
        """
        if self.pattern.name != "tripod":
            raise GaitError("controllers/gait.py: limb_state is the tripod's; use gait_state")
        tau, g, body, footholds, _, landed = self._state_at(t)
        return PeriodState(
            gamma=g,
            body=np.array(relative_pose3(self._start.tolist(), body)),
            footholds=express(self._start, footholds),
            first_half=tau < 0.5 * self._period,
            a_landed=bool(landed[0]),  # group 0 is tripod A (lifts at 0)
        )

    def gait_state(self, t) -> GaitState:
        """Where the gait stands at ``t`` for :class:`controllers.limb.GaitLimbKernel`."""
        _, g, body, footholds, lifted, landed = self._state_at(t)
        return GaitState(
            gamma=g,
            body=np.array(relative_pose3(self._start.tolist(), body)),
            footholds=express(self._start, footholds),
            pattern=self.pattern,
            lifted=self._per_leg(lifted),
            landed=self._per_leg(landed),
        )

    def _end_footholds(self, u) -> np.ndarray:
        """p0 at the end body pose of the current period for stride ``u``, (6, 2)."""
        return place(self._predict(u, 1.0), self._p0)

    # ---- one instant -------------------------------------------------------------
    def step(self, t, u, body_pose=None, surface_in_body=None) -> GaitCommand:
        """Joint targets, cup commands and phases at time ``t`` for the current stride.

        Args:
            t: time [s]; normally in ``[t0, t0 + T)`` of the current period (later times
                hold the end configuration until the next :meth:`start_period`).
            u: current stride (S_l, Psi, S_z) [m, rad, rad].
            body_pose: body pose (x, y, theta) the IK expresses the feet in; ``None``
                uses :meth:`planned_body_pose`.
            surface_in_body: measured support surface ``(n, h)`` seen from the body:
                its unit normal ``n`` (3,) in body coordinates (pointing from the surface
                to the body) and the body origin's height ``h`` [m] above it; ``None``
                assumes the nominal surface ``z = -height`` (module docstring,
                "Measured surface").

        Returns:
            :class:`GaitCommand`.

        Raises:
            GaitError: called before :meth:`start_period`.
        """
        if self._footholds is None:
            raise GaitError("controllers/gait.py: step called before start_period")
        u = np.asarray(u, dtype=float).reshape(3)
        cfg = self.config
        T = self._period
        tau = float(t) - self._t0
        explicit = body_pose is not None
        self._take_stride(tau, u, switch=not explicit or cfg.swing_frame == "world")
        body_plan = self._plan_pose.copy()
        body = np.asarray(body_pose, dtype=float).reshape(3).copy() if explicit else body_plan
        self._planned_ik = not explicit
        if explicit and cfg.swing_frame == "body":
            # The swing rides on the caller's body: switch where that body is now.
            for k, (idx, _, d) in enumerate(self._groups):
                if tau >= d * T and not self._landed[k]:
                    self._footholds[idx] = place(body, self._td_rel(k, u))
                    self._landed[k] = True
            for k, (idx, a, _) in enumerate(self._groups):
                if a > 0.0 and tau >= a * T and not self._lifted[k]:
                    self._lo_rel[idx] = express(body, self._footholds[idx])
                    self._lifted[k] = True
        body_swing = cfg.swing_frame == "body"

        # Six feet as floats (lists) until the IK: the operations of the array form,
        # in its order, without the small-array calls.
        feet_xy = self._footholds.tolist()  # stance feet stand on their footholds
        feet_z = [0.0] * N_LEGS
        phase = [STANCE] * N_LEGS
        swing_gf = [0.0] * N_LEGS  # Gamma_F of each swing foot (for the measured surface)
        for k, (idx, a, d) in enumerate(self._groups):
            lo_t, td_t = a * T, d * T
            # A group lifting at the period start swings from it (also for tau < 0).
            if not (tau < td_t and (a == 0.0 or tau >= lo_t)):
                continue
            if not self._lifted[k]:
                # Lift-off at t0: the foothold seen from the body then.
                ref = body if explicit else self._start
                self._lo_rel[idx] = express(ref, self._footholds[idx])
                self._lifted[k] = True
            s = min(max((tau - lo_t) / (td_t - lo_t), 0.0), 1.0)
            gf, lift = swing_profile(s)
            if body_swing:
                # lo_rel + gf (td_rel - lo_rel), placed under the body
                lo_rel = self._lo_rel[idx].tolist()
                td_rel = self._td_rel(k, u).tolist()
                mid = [
                    [lx + gf * (tx - lx), ly + gf * (ty - ly)]
                    for (lx, ly), (tx, ty) in zip(lo_rel, td_rel, strict=True)
                ]
                swing_xy = place_xy(body, mid)
            else:
                lo = self._footholds[idx]
                swing_xy = (lo + gf * (self._end_footholds(u)[idx] - lo)).tolist()
            z = (self.swing_lift(td_t - lo_t) + cfg.press_depth) * lift
            for j, xy in zip(self._group_legs[k], swing_xy, strict=True):
                feet_xy[j] = xy
                feet_z[j] = z
                phase[j] = SWING
                swing_gf[j] = gf
        phase = np.array(phase, dtype=np.int8)

        suction = self._suction(tau)
        if cfg.press_depth:
            feet_z = [z - cfg.press_depth for z in feet_z]
        height = self.geom.height
        feet = np.array([[x, y, z] for (x, y), z in zip(feet_xy, feet_z, strict=True)])
        foot_body = np.array(
            [
                [x, y, z - height]
                for (x, y), z in zip(express_xy(body, feet_xy), feet_z, strict=True)
            ]
        )
        if surface_in_body is not None and not self._nominal_surface(surface_in_body):
            held = self._landing_weight(tau, phase)
            foot_body[:, 2] += self._surface_offset(
                foot_body, phase, surface_in_body, np.array(swing_gf), held
            )
        ik = leg_ik(foot_body, self.geom)
        return GaitCommand(
            q=ik.q, suction=suction, phase=phase, feet_world=feet, body_pose=body, ik=ik
        )

    def swing_lift(self, duration: float) -> float:
        """Peak lift [m] of a swing lasting ``duration`` [s]: ``lift_height``, lowered to
        ``lift_speed duration / pi`` where the cosine lift would move the foot target
        faster than ``lift_speed`` (module docstring, "Short swings")."""
        cfg = self.config
        return min(cfg.lift_height, cfg.lift_speed * duration / math.pi)

    def _nominal_surface(self, surface) -> bool:
        """The measured surface is exactly the nominal one (normal +z, height L3 + L4): the
        shift of :meth:`_surface_offset` is then exactly zero (the kinematic model)."""
        n, h = surface
        return n[0] == 0.0 and n[1] == 0.0 and n[2] == 1.0 and h == self.geom.height

    def _landing_weight(self, tau: float, phase) -> np.ndarray | None:
        """(6,) weights of the measured surface for stance feet that landed lately (None
        without ``landing_hold``): 1 up to ``landing_hold`` after touch-down, then down to
        0 linearly over as long again.

        Group k lands at ``d_k T``; earlier in the period it stands since its landing in
        the previous one, ``(1 - d_k) T`` before the period start (the previous period's
        length taken as this one's).
        """
        hold = self.config.landing_hold
        if not hold:
            return None
        T = self._period
        w = np.zeros(N_LEGS)
        for idx, _, d in self._groups:
            since = tau - d * T if tau >= d * T else tau + (1.0 - d) * T
            w[idx] = min(max(2.0 - since / hold, 0.0), 1.0)
        return np.where(phase == STANCE, w, 0.0)

    def _surface_offset(self, foot_body, phase, surface, swing_gf, held=None) -> np.ndarray:
        """Normal shift of the foot targets that puts the nominal surface on the measured one.

        The measured surface in the body frame is ``n . p + h = 0``; a foot at body-frame
        ``(x, y)`` reaches it at ``z_m = -(h + n_x x + n_y y) / n_z``. The shift from the
        nominal ``z = -height`` is weighted by ``Gamma_F(s)`` for swing feet (``s`` their
        swing phase, ``swing_gf``), and by 0 for stance feet (1 when
        ``surface_legs = "all"``; at least ``held`` for feet that landed lately:
        :meth:`_landing_weight`).
        """
        n = np.asarray(surface[0], dtype=float).reshape(3)
        h = float(surface[1])
        nx, ny, nz = n.tolist()
        if not (
            math.isfinite(nx)
            and math.isfinite(ny)
            and math.isfinite(nz)
            and math.isfinite(h)
            and nz > 0.5
        ):
            raise GaitError(
                "controllers/gait.py: surface_in_body needs a finite unit normal with n_z > 0.5"
                f" and a finite height, got n = {n.tolist()!r}, h = {h!r}"
            )
        height = self.geom.height
        stance_w = 1.0 if self.config.surface_legs == "all" else 0.0
        held = [-math.inf] * N_LEGS if held is None else held.tolist()
        out = []
        # Six legs: per-leg floats, the operations of the array expressions
        #   z_m = -(h + n_x x + n_y y) / n_z,  w = max(gf if swing else stance_w, held)
        # in their order (Python's max is numpy's maximum here: no NaN can occur).
        for (x, y, _), ph, gf, hd in zip(
            foot_body.tolist(), phase.tolist(), swing_gf.tolist(), held, strict=True
        ):
            z_m = -(h + nx * x + ny * y) / nz
            w = gf if ph == SWING else stance_w
            if hd > w:
                w = hd
            out.append(w * (z_m + height))
        return np.array(out)

    def _switch(self, tau) -> None:
        """Lift-offs and touch-downs at exactly ``a_k T`` and ``d_k T``, however the calls
        fall around them.

        The plan between the last call and now moved with the last stride, so a switch
        uses the plan at the switching instant with that stride: a group lifting off at
        ``a_k T > 0`` keeps its foothold seen from the plan then, a group landing lands
        on p0 at the end pose predicted then (where its swing was heading). These are
        the configurations :class:`controllers.limb.GaitLimbKernel` checked.
        """
        T = self._period
        for k, (idx, a, d) in enumerate(self._groups):
            if a > 0.0 and tau >= a * T and not self._lifted[k]:
                self._lo_rel[idx] = express(self._pose(self._u_last, a), self._footholds[idx])
                self._lifted[k] = True
            if tau >= d * T and not self._landed[k]:
                end = self._pose(self._u_last, 1.0)
                self._footholds[idx] = place(end, self._group_p0[k])
                self._landed[k] = True

    def _td_rel(self, k, u) -> np.ndarray:
        """Touch-down targets of group k in the body frame: its end footholds seen from
        the planned body at touch-down ``d_k``, (n_k, 2)."""
        d = self._groups[k][2]
        e = self._pose(u, 1.0)
        m = self._pose(u, d)
        # The end pose seen from the touch-down pose, then p0 placed in it: one transform.
        return place(relative_pose3(m, e), self._group_p0[k])

    def _suction(self, tau) -> np.ndarray:
        """Cup commands at ``tau`` after the period start (module docstring): group k's cups
        are off on ``[a_k T - lead, d_k T - engage)`` and from the next lift-off's
        ``(a_k + 1) T - lead`` on."""
        T = self._period
        lead = self.config.suction_lead
        engage = self.config.suction_engage
        out = np.empty(N_LEGS)
        for idx, a, d in self._groups:
            off = (a * T - lead <= tau < d * T - engage) or tau >= (a + 1.0) * T - lead
            out[idx] = 0.0 if off else 1.0
        return out


#: The paper's gait: :class:`Gait` with the default (tripod) pattern.
TripodGait = Gait
