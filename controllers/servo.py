"""Servo speed limits and the stride periods they allow.

Why joint rates scale with 1/T. In a stride period of length T the configured gait
(:mod:`controllers.gait`, :mod:`controllers.gait_pattern`: tripod, ripple, wave or
custom) moves every foot along a path fixed by the stride u alone: a swing foot of leg
j from its lift-off foothold to its touch-down foothold in the body frame, with the phase
``s = (t - a_j T) / ((1 - beta) T)`` (``beta`` the duty factor, so the tripod's swing
lasts T/2 and the wave gait's T/6) through the cycloid ``Gamma_F(s)`` and the lift
``(1 - cos 2 pi s) / 2``; a stance foot latched in the plane while the body moves by
``Gamma_B(t/T)``, linear in ``t/T``. The joint angles are the IK of those feet, so for a
stride held over the period they are a function ``q(tau; u)`` of ``tau = t / T`` alone,
and every joint rate is

    dq/dt = (dq/dtau) / T,   so   max_t |dq_j/dt| = K_j(u) / T,
    K_j(u) = max_tau |dq_j/dtau (tau; u)|   over the legs of joint kind j.

For a servo of speed omega_j the period must therefore last at least

    T_min(u) = max_j K_j(u) / omega_j,

and a reference of stride length S_l asked for in a period T_sp is too fast for the
servos when T_sp < T_min. Where the swing dominates, K is the cycloid's peak rate
``max Gamma_F' = 2`` over the swing (``2 / (1 - beta)`` per period: 4 for the tripod,
12 for the wave gait) times the joint travel per unit foot displacement; the lift
contributes ``pi h / ((1 - beta) T)`` of foot speed even for u = 0, so T_min(0) > 0.
:func:`rate_coefficients` evaluates ``K(u)`` from the gait itself (sampled over one
period at T = 1, central differences), so the bound is the one of the gait the robot
runs. The gait's ``lift_speed`` lowers the lift of short swings (``h`` then depends on
T, not on tau alone); ``K`` is evaluated with the full ``lift_height`` (``lift_speed``
off), the largest lift of any period, so a bounded lift only lowers the lift's share
and ``K / T`` stays the bound. The tests check the 1/T scaling and the bound against the
rates of a gait run at T_min.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from controllers.exceptions import WelchError
from controllers.gait import GaitConfig, TripodGait
from controllers.geometry import RobotGeometry

N_SAMPLES = 120  # [-] samples of one period for K(u)


@dataclasses.dataclass(frozen=True)
class ServoSpeeds:
    """Speed limits of the joint kinds q1..q4 and the period headroom the controller keeps."""

    speed: tuple[float, float, float, float]  # [rad/s] profile velocity of q1..q4
    # [-] share of the speed a reference stride may use; the rest is left to the MPC's
    # stride corrections and the servos' tracking
    headroom: float = 0.8

    def __post_init__(self):
        if len(self.speed) != 4 or not all(math.isfinite(v) and v > 0 for v in self.speed):
            raise WelchError(f"controllers/servo.py: speed = {self.speed!r}, allowed 4 values > 0")
        if not (0.0 < self.headroom <= 1.0):
            raise WelchError(f"controllers/servo.py: headroom = {self.headroom!r}, allowed (0, 1]")

    @property
    def speed_array(self) -> np.ndarray:
        return np.asarray(self.speed, dtype=float)


def joint_trajectory(
    geom: RobotGeometry, u, gait: GaitConfig | None = None, n: int = N_SAMPLES
) -> tuple[np.ndarray, np.ndarray]:
    """The gait's joint targets over one period of length 1 with the stride ``u`` held.

    Returns:
        ``(tau, q)``: (n + 1,) phases in [0, 1] and (n + 1, 6, 4) [rad] targets.
    """
    cfg = gait if gait is not None else GaitConfig()
    # the full lift at any T: the rates of the period scale exactly with 1/T
    g = TripodGait(geom, dataclasses.replace(cfg, lift_speed=math.inf))
    g.start_period(0.0, 1.0, np.zeros(3))
    u = np.asarray(u, dtype=float).reshape(3)
    tau = np.linspace(0.0, 1.0, n + 1)
    tau[-1] = 1.0 - 1e-9  # the period's last instant (1.0 itself holds the end)
    q = np.array([g.step(float(t), u).q for t in tau])
    return tau, q


def rate_coefficients(geom: RobotGeometry, u, gait: GaitConfig | None = None) -> np.ndarray:
    """``K_j(u)``: the largest ``|dq_j / dtau|`` of each joint kind over a period, (4,) [rad].

    The peak joint rate of a period of length T is ``K / T`` (module docstring).
    """
    tau, q = joint_trajectory(geom, u, gait)
    rate = np.abs(np.diff(q, axis=0)) / np.diff(tau)[:, None, None]
    return rate.reshape(-1, 4).max(axis=0)


def shortest_period(
    geom: RobotGeometry, u, servo: ServoSpeeds, gait: GaitConfig | None = None
) -> float:
    """``T_min(u) = max_j K_j(u) / (headroom omega_j)`` [s]: the shortest period in which
    the gait moves every joint within its share of the servo speed."""
    k = rate_coefficients(geom, u, gait)
    return float(np.max(k / (servo.headroom * servo.speed_array)))


def longest_stride(
    geom: RobotGeometry,
    period: float,
    servo: ServoSpeeds,
    gait: GaitConfig | None = None,
    s_max: float = 0.5,
) -> float:
    """The longest straight stride S_l [m] (Psi = S_z = 0) a period of ``period`` seconds
    allows: ``T_min((S_l, 0, 0)) = period``, by bisection (0 when even a step on the spot
    is too fast, ``s_max`` when that is still slow enough)."""
    return _largest(lambda s: shortest_period(geom, (s, 0.0, 0.0), servo, gait) <= period, s_max)


@dataclasses.dataclass(frozen=True, eq=False)
class Retiming:
    """The reference and key points as the servos can follow them."""

    reference: object  # controllers.references.Reference (the base when nothing changed)
    segmentation: object  # controllers.planning.Segmentation on the retimed clock
    too_fast: bool  # some period of the reference was shorter than T_min
    shortest_required_s: float  # [s] the largest T_min over the periods' strides
    slowdown: float  # [-] retimed length / reference length of the segmented span


def retime_for_servos(seg, reference, geom: RobotGeometry, servo: ServoSpeeds, gait=None):
    """Stretch every stride period to at least ``T_min`` of its common stride (Eq. 19).

    Period i of the segmentation asks for the stride between key points P_i and P_{i+1}
    in T_i; where T_i < T_min(u_i) it is given T_min(u_i) instead, and the reference is
    run slower inside it (:class:`controllers.references.RetimedReference`): the robot
    is led along the same path as fast as its servos allow, and falls behind the
    reference's own clock. Returns a :class:`Retiming`.
    """
    from controllers.planning import Segmentation
    from controllers.references import RetimedReference

    periods = np.asarray(seg.periods, dtype=float)
    cache: dict = {}  # strides repeat along lines and arcs: T_min per stride to 1e-4

    def t_min_of(u):
        key = tuple(np.round(np.asarray(u, dtype=float), 4))
        if key not in cache:
            cache[key] = shortest_period(geom, u, servo, gait)
        return cache[key]

    t_min = np.array([t_min_of(seg.common_stride(i)) for i in range(len(periods))])
    new_periods = np.maximum(periods, t_min)
    required = float(t_min.max()) if len(t_min) else 0.0
    if not np.any(t_min > periods):
        return Retiming(reference, seg, False, required, 1.0)
    times = float(seg.times[0]) + np.concatenate([[0.0], np.cumsum(new_periods)])
    retimed = Segmentation(
        times=times, poses=seg.poses, periods=new_periods, stride_length=seg.stride_length
    )
    ref = RetimedReference(reference, times, seg.times)
    slowdown = float(new_periods.sum() / periods.sum())
    return Retiming(ref, retimed, True, required, slowdown)


#: How :class:`StrideGovernor` brings a stride onto the servos' diamond.
GOVERNOR_MODES = ("uniform", "turn_first")


class StrideGovernor:
    """Keeps the stride a controller asks for within what the servos can move in a period.

    For a period of length T the longest straight stride ``S_l,max(T)`` and the largest
    turn ``S_z,max(T)`` (each alone, :func:`shortest_period` at the full servo speed)
    bound the stride by the diamond ``|S_l| / S_l,max + |S_z| / S_z,max <= 1``, exact
    where ``K(u)`` is affine in ``|S_l|`` and ``|S_z|`` (the swing travel grows with
    both); a stride outside it is scaled back onto it (Psi kept). ``T_min`` of straight
    strides and of turns is evaluated once on a grid (21 points each, 0-0.4 m and
    0-1 rad) and inverted by linear interpolation for each period length.

    ``mode`` says how a stride outside the diamond is brought onto it: ``"uniform"``
    scales ``S_l`` and ``S_z`` by the same factor; ``"turn_first"`` keeps the turn (up to
    ``S_z,max``) and shortens ``S_l`` to what the diamond leaves, ``S_l,max (1 - |S_z| /
    S_z,max)``, so a heading correction is not cut back to make room for the stride. Both
    end on the diamond: the servo-speed bound is the same.
    """

    def __init__(
        self,
        geom: RobotGeometry,
        servo: ServoSpeeds,
        gait=None,
        ts: float = 0.01,
        mode: str = "uniform",
    ):
        if mode not in GOVERNOR_MODES:
            raise ValueError(
                f"controllers/servo.py: StrideGovernor mode = {mode!r}, allowed {GOVERNOR_MODES}"
            )
        self.mode = mode
        self.geom = geom
        self.servo = dataclasses.replace(servo, headroom=1.0)
        self.gait = gait
        self.ts = ts
        self._cache: dict[int, tuple[float, float]] = {}
        self._grid = None
        self.scaled = 0  # ticks whose stride was scaled back

    def _tables(self):
        """T_min of straight strides and of turns on the spot over a grid (once): T_min
        grows with the stride, so ``S_max(T)`` is the grid's inverse."""
        if self._grid is None:
            g, sv, gc = self.geom, self.servo, self.gait
            s_grid = np.linspace(0.0, 0.4, 21)
            z_grid = np.linspace(0.0, 1.0, 21)
            t_s = [shortest_period(g, (v, 0.0, 0.0), sv, gc) for v in s_grid]
            t_z = [shortest_period(g, (0.0, 0.0, v), sv, gc) for v in z_grid]
            self._grid = (s_grid, np.maximum.accumulate(t_s), z_grid, np.maximum.accumulate(t_z))
        return self._grid

    def bounds(self, period: float) -> tuple[float, float]:
        """``(S_l,max [m], S_z,max [rad])`` for a period of ``period`` seconds."""
        key = int(round(period / self.ts))
        if key not in self._cache:
            s_grid, t_s, z_grid, t_z = self._tables()
            s_l = _inverse(period, t_s, s_grid)
            s_z = _inverse(period, t_z, z_grid)
            self._cache[key] = (s_l, s_z)
        return self._cache[key]

    def __call__(self, u, period: float) -> np.ndarray:
        u = np.asarray(u, dtype=float).reshape(3)
        s_l, s_z = self.bounds(period)
        if s_l <= 0.0 or s_z <= 0.0:
            self.scaled += 1
            return np.array([0.0, u[1], 0.0])
        load = abs(u[0]) / s_l + abs(u[2]) / s_z
        if load <= 1.0:
            return u
        self.scaled += 1
        if self.mode == "turn_first":
            turn = min(abs(u[2]) / s_z, 1.0)
            s_l_left = s_l * (1.0 - turn)
            s_lon = math.copysign(min(abs(u[0]), s_l_left), u[0])
            return np.array([s_lon, u[1], math.copysign(turn * s_z, u[2])])
        return np.array([u[0] / load, u[1], u[2] / load])


def _inverse(period: float, t_grid, x_grid) -> float:
    """The largest x of the grid's piecewise-linear ``T_min(x)`` with ``T_min(x) <= period``
    (0 below the grid, its last x above it)."""
    if period < t_grid[0]:
        return 0.0
    if period >= t_grid[-1]:
        return float(x_grid[-1])
    k = int(np.searchsorted(t_grid, period, side="right"))  # t_grid[k-1] <= period < t_grid[k]
    t0, t1 = t_grid[k - 1], t_grid[k]
    w = 0.0 if t1 == t0 else (period - t0) / (t1 - t0)
    return float(x_grid[k - 1] + w * (x_grid[k] - x_grid[k - 1]))


def _largest(fits, x_max: float) -> float:
    if not fits(0.0):
        return 0.0
    if fits(x_max):
        return x_max
    lo, hi = 0.0, x_max
    for _ in range(16):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo
