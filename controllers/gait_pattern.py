"""Rhythmic gaits as a duty factor and six phase offsets (tripod, ripple, wave, custom).

A gait pattern says, for every leg j, when it swings inside a stride period: with the
period's phase ``s = (t - t0) / T_sp`` in [0, 1), leg j lifts off at ``s = a_j`` (its
offset) and touches down at ``s = d_j = a_j + 1 - beta``, ``beta`` the duty factor (the
fraction of the period a leg stands). Every leg swings exactly once per period, and the
swing lies inside the period (``0 <= a_j <= beta``): stride periods have different
lengths (Eq. 17-18) and each has its own stride, so a swing that crossed a period
boundary would belong to two strides. Hence at every period boundary every foot
stands, at its nominal position p0 relative to the body, as the paper assumes for the
tripod ({O_s}, {O_e} of Sec. 3.1) — and a switch of gait at a boundary needs no
transition.

Shipped patterns (legs numbered 1..6 counter-clockwise, leg j + 3 opposite leg j):

* ``tripod``: beta = 1/2; legs 1, 3, 5 lift at 0, legs 2, 4, 6 at 1/2 (the paper's).
* ``ripple`` (tetrapod): beta = 2/3; the three pairs of opposite legs lift one after
  the other: legs 1 and 4 at 0, legs 2 and 5 at 1/3, legs 3 and 6 at 2/3. Four feet
  stand at every instant, two opposite pairs, whose diagonals cross at the centre.
* ``wave``: beta = 5/6; one leg at a time, in the order 1, 2, 3, 4, 5, 6 around the body
  (leg j lifts at (j - 1)/6). Five feet stand at every instant.
* ``custom``: the user's ``duty`` and ``offsets``.

Eq. 1-4 for any duty factor (the derivation; docs/gaits.md):

* The stride ``u = (S_l, Psi, S_z)`` stays the body's whole motion over one stride
  period, in the frame Sigma_{i-1} at its start (Eq. 1-2 unchanged). In one period
  every leg swings once, so a foot moves through the plane by one stride per period,
  whatever beta: the body and each foot advance by the same stride.
* Gamma_B stays linear (``tau / T``): at every instant at least three feet stand with
  the centre inside their polygon (the validation below), so nothing forces the body
  to pause or speed up inside the period; the body moves at the constant velocity
  ``u / T`` and Eq. 3-4 (the MPC's model) do not depend on the gait at all. What
  depends on beta is where the feet are relative to the body: the limb constraints.
* Leg j stands on ``[0, a_j]`` and ``[d_j, 1]`` of the period and swings in between.
  A foot standing from the period start stays where p0 was under B(0) and is seen
  from the body at its lift-off ``B(a_j)``; a foot landing at ``d_j`` lands on p0 under
  ``B(1)`` (every foot is at p0 at the period end) and is seen from ``B(d_j)``. With
  ``e^{i x}`` the rotation by x and feet as complex numbers:

      lift-off:   p_f = e^{-i a S_z} p0 - a S_l e^{i (Psi - a S_z)}
      touch-down: p_f = e^{+i c S_z} p0 + c S_l e^{i (Psi - d S_z)},  c = 1 - d

  For the tripod (a = 1/2 for legs 2, 4, 6; d = 1/2, c = 1/2 for legs 1, 3, 5) these
  are Eq. 8 with lambda = -1 and +1. Relative to the body a stance foot travels the
  fraction ``a_j + (1 - d_j) = beta`` of the stride, split into ``a_j`` behind p0 and
  ``1 - d_j`` ahead of it; :attr:`GaitPattern.excursion` is the largest share.
* Eq. 16-18: the stride that fits the limbs is set by those shares. At ``S_l = 0`` the
  rows depend on ``c S_z`` only, so the S_z extent of the feasible region D scales
  exactly with ``(1/2) / excursion`` (tripod +-1.334 rad, ripple +-1.000, wave
  +-0.800 with the structural bounds); S_l,max and hence Eq. 16's mean stride shrink
  too (0.177, 0.142, 0.138 m), and Eq. 17-18 cut the reference into more, shorter
  periods. A swing lasts ``(1 - beta) T_sp``: it must outlast the cups' engage lead
  (``T_sp > suction_engage / (1 - beta)``), and the swing foot moves ``1 / (1 - beta)``
  times as fast as the body (2, 3, 6).

Validation (:func:`check_pattern`): offsets in [0, beta] (swing inside the period), at
least three feet in stance at every instant, and the body centre (the centre of mass,
which the model puts there) strictly inside the support polygon of the stance feet at
their nominal positions p0 at every instant (static stability with a positive margin;
the margin of each support set is :func:`support_margin`).
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

from controllers.exceptions import KeyedError
from controllers.messages import not_one_of

NAMED_GAITS = ("tripod", "ripple", "wave")  # the patterns with a name (and no offsets)
GAIT_TYPES = (*NAMED_GAITS, "custom")
_STABILITY_TOL = 1e-9  # [m] a support margin below this is not stable


class GaitPatternError(KeyedError):
    """A gait pattern that cannot be walked (bad offsets, too few feet, unstable)."""


@dataclasses.dataclass(frozen=True)
class GaitPattern:
    """Duty factor and per-leg lift-off phases of a rhythmic gait (module docstring)."""

    name: str  # "tripod" | "ripple" | "wave" | "custom"
    duty: float  # [-] beta, the fraction of the period a leg stands
    offsets: tuple[float, float, float, float, float, float]  # [-] lift-off phase a_j

    # The limb kernels ask for the phases at every control step: computed once per
    # pattern, kept outside the fields (equality, hash and repr are the fields') and
    # not pickled (:meth:`__getstate__`).
    @functools.cached_property
    def lift(self) -> np.ndarray:
        """Lift-off phases a_j, shape (6,), read-only."""
        return _phases(self.offsets, self.duty)[0]

    @functools.cached_property
    def touchdown(self) -> np.ndarray:
        """Touch-down phases d_j = a_j + 1 - beta, shape (6,) (:func:`_touchdown`),
        read-only."""
        return _phases(self.offsets, self.duty)[1]

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in ("lift", "touchdown")}

    @property
    def groups(self) -> tuple[tuple[tuple[int, ...], float, float], ...]:
        """Legs that swing together: ``((legs, a, d), ...)`` sorted by lift-off phase."""
        return _groups(self.offsets, self.duty)

    @property
    def stance_count(self) -> int:
        """Fewest feet in stance at any instant of the period."""
        return min(len(s) for s in self.support_sets())

    @property
    def excursion(self) -> float:
        """Largest fraction of a period's stride a foot travels relative to the body on one
        side of its nominal position: ``max_j max(a_j, 1 - d_j)`` (tripod 1/2, ripple
        2/3, wave 5/6). Eq. 16's stride scales with its inverse (docs/gaits.md)."""
        return max(max(a, 1.0 - d) for _, a, d in self.groups)

    def swinging(self, phase: float) -> np.ndarray:
        """Legs in swing at ``phase`` in [0, 1) (bool (6,)): ``a_j <= phase < d_j``."""
        return (self.lift <= phase) & (phase < self.touchdown)

    def support_sets(self) -> list[tuple[int, ...]]:
        """The distinct sets of stance legs over the period (each a sorted leg tuple)."""
        cuts = sorted({0.0, 1.0, *self.lift.tolist(), *self.touchdown.tolist()})
        sets = []
        for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
            if hi - lo <= 1e-12:
                continue
            stance = tuple(int(j) for j in np.flatnonzero(~self.swinging(0.5 * (lo + hi))))
            if stance not in sets:
                sets.append(stance)
        return sets


def _touchdown(a: float, duty: float, offsets) -> float:
    """``a + 1 - duty``, put exactly on another leg's lift-off phase (or on 1) when it is
    within 1e-9 of it: in floating point 0 + (1 - 2/3) is 1 ulp above 1/3, which would
    let two pairs of the ripple swing together for that instant."""
    d = a + (1.0 - duty)
    for other in (*offsets, 1.0):
        if abs(d - other) <= 1e-9:
            return float(other)
    return d


@functools.lru_cache(maxsize=64)
def _phases(offsets, duty) -> tuple[np.ndarray, np.ndarray]:
    """Read-only arrays (lift-off a_j, touch-down d_j) of a pattern: the limb kernels ask
    for them at every control step."""
    out = (
        np.asarray(offsets, dtype=float),
        np.asarray([_touchdown(a, duty, offsets) for a in offsets], dtype=float),
    )
    for v in out:
        v.flags.writeable = False
    return out


@functools.lru_cache(maxsize=64)
def _groups(offsets, duty):
    out = {}
    for j, a in enumerate(offsets):
        out.setdefault(float(a), []).append(j)
    return tuple((tuple(legs), a, _touchdown(a, duty, offsets)) for a, legs in sorted(out.items()))


def support_margin(feet_xy, stance) -> float:
    """Signed distance [m] of the origin from the edges of the stance feet's convex hull.

    Positive inside (static stability with that margin), zero on an edge, negative
    outside; fewer than three feet give ``-inf``.
    """
    pts = np.asarray(feet_xy, dtype=float)[list(stance)]
    if len(pts) < 3:
        return -math.inf
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    pts = pts[np.argsort(ang)]
    margin = math.inf
    # The origin is inside a convex polygon iff it is left of every counter-clockwise
    # edge; for feet sorted by azimuth that are not all within a half plane the sorted
    # polygon is the hull (feet of this robot sit on a circle about the centre).
    for p, q in zip(pts, np.roll(pts, -1, axis=0), strict=True):
        e = q - p
        n = float(np.hypot(e[0], e[1]))
        if n == 0.0:
            continue
        cross = (e[0] * (-p[1]) - e[1] * (-p[0])) / n  # left of edge p -> q: positive
        margin = min(margin, cross)
    return float(margin)


def preset(name: str) -> GaitPattern:
    """The shipped pattern ``name`` (``tripod``, ``ripple``, ``wave``)."""
    if name == "tripod":
        return GaitPattern("tripod", 0.5, (0.0, 0.5, 0.0, 0.5, 0.0, 0.5))
    if name == "ripple":
        third = 1.0 / 3.0
        return GaitPattern("ripple", 2.0 / 3.0, (0.0, third, 2 * third, 0.0, third, 2 * third))
    if name == "wave":
        return GaitPattern("wave", 5.0 / 6.0, tuple(j / 6.0 for j in range(6)))
    raise GaitPatternError.of("gait.type", not_one_of(name, NAMED_GAITS))


TRIPOD = preset("tripod")


def make_pattern(kind: str, duty=None, offsets=None, where: str = "gait") -> GaitPattern:
    """The pattern of a ``[gait]`` table: a shipped ``kind``, or ``custom`` with both
    ``duty`` and ``offsets``.

    Raises:
        GaitPatternError: unknown kind, duty/offsets with a shipped kind or missing for
            ``custom``, or a pattern :func:`check_pattern` rejects.
    """
    if kind not in GAIT_TYPES:
        raise GaitPatternError.of(f"{where}.type", not_one_of(kind, GAIT_TYPES))
    if kind != "custom":
        if duty is not None or offsets is not None:
            key = "duty" if duty is not None else "offsets"
            raise GaitPatternError.of(
                f"{where}.{key}", f'is allowed only with type = "custom", got type = {kind!r}'
            )
        return preset(kind)
    if duty is None or offsets is None:
        key = "duty" if duty is None else "offsets"
        raise GaitPatternError.of(
            f"{where}.{key}", 'is missing (type = "custom" needs duty and offsets)'
        )
    pat = GaitPattern("custom", float(duty), tuple(float(a) for a in offsets))
    check_pattern(pat, where)
    return pat


def check_pattern(pat: GaitPattern, where: str = "gait", feet_xy=None) -> None:
    """Raise :class:`GaitPatternError` unless ``pat`` can be walked (module docstring).

    ``feet_xy`` (6, 2): nominal feet in the body frame for the stability check (default:
    six feet on a circle at 60 degree spacing, which is this robot's layout).
    """
    b = pat.duty
    if not (math.isfinite(b) and 0.0 < b < 1.0):
        raise GaitPatternError.of(f"{where}.duty", f"must be in (0, 1), got {b!r}")
    if len(pat.offsets) != 6:
        raise GaitPatternError.of(f"{where}.offsets", f"must hold 6 values, got {len(pat.offsets)}")
    for j, a in enumerate(pat.offsets):
        if not (math.isfinite(a) and 0.0 <= a <= b + 1e-12):
            raise GaitPatternError.of(
                f"{where}.offsets[{j}]",
                f"must be in [0, duty = {b:.6g}] (a swing of 1 - duty "
                f"that ends inside the stride period), got {a!r}",
            )
    for stance in pat.support_sets():
        if len(stance) < 3:
            legs = ", ".join(str(j + 1) for j in stance) or "none"
            raise GaitPatternError.of(
                f"{where}.offsets",
                "must keep at least 3 feet in stance at every instant, got "
                f"only {len(stance)} feet in stance (legs {legs})",
            )
    if feet_xy is None:
        ang = np.arange(6) * (np.pi / 3.0)
        feet_xy = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    for stance in pat.support_sets():
        m = support_margin(feet_xy, stance)
        if not m > _STABILITY_TOL:
            legs = ", ".join(str(j + 1) for j in stance)
            raise GaitPatternError.of(
                f"{where}.offsets",
                "must keep the body centre inside the stance feet's support "
                f"polygon at every instant, got stance legs {legs} (margin {m:.4g} m)",
            )
