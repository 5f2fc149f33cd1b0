"""The testbed's checks of every physics step, whatever controller runs.

The plants apply an action and return what happened at each physics step inside the
tick (:class:`welch_sim.plant.PlantTick`); :class:`Monitor` turns that into the counts a
run reports (:class:`TickChecks`): joint-limit violations and the largest excess over a
range, the largest horizontal leg stretch, and cup detachments. The checks look at the
robot only (measured joints, cup commands, contacts), never at a controller's internals,
so a plug-in controller is checked exactly as the paper's is.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.geometry import RobotGeometry

LIMIT_TOLERANCE = 1e-3  # [rad] a measured joint counts as violating beyond this


def limit_excess(q: np.ndarray, geom: RobotGeometry) -> np.ndarray:
    """Per-joint excess over the joint range [rad] (0 inside), any leading shape.

    ``|controllers.ik.joint_range_excess|`` in fewer array operations (the monitor runs
    it every tick): ``q - hi`` above the range, ``lo - q`` below it (exactly
    ``-(q - lo)``), 0 inside.
    """
    lo, hi = geom.joint_bounds
    q = np.asarray(q, dtype=float)
    return np.maximum(np.maximum(q - hi, lo - q), 0.0)


def horizontal_stretch(q: np.ndarray, geom: RobotGeometry) -> np.ndarray:
    """Horizontal stretch L_s of every leg from joint angles [m].

    The distance from the joint-1 axis to the ankle (joint 4) in the leg plane: the
    foot-to-hip stretch of Eq. 9 with the cup perpendicular to the surface (foot under
    the ankle), and independent of how the cup-pitch joint happens to sit.
    """
    q = np.asarray(q, dtype=float)
    p2 = q[..., 1]
    p3 = p2 + q[..., 2]
    return np.abs(geom.l1 + geom.l2 * np.cos(p2) + geom.l3 * np.sin(p3))


@dataclasses.dataclass
class TickChecks:
    """The checks of one control tick (every physics step inside it)."""

    violations: int  # joint-steps outside their range by more than LIMIT_TOLERANCE
    max_excess: float  # [rad] largest excess over a limit in this tick (0 if none)
    max_stretch: float  # [m] largest horizontal foot-to-hip distance in this tick
    detached_legs: tuple[int, ...] = ()  # legs (1..6) whose cups lost contact while held on

    @property
    def detached(self) -> int:
        """Cups that lost contact while held on (counted once per event)."""
        return len(self.detached_legs)


class Monitor:
    """Counts what a tick did to the robot, from the measured joints of every step.

    Detachment: a cup commanded on (suction > 0.5) that has touched the surface since
    its command turned on and no longer touches it at a tick's end, while still
    commanded on; counted once per event (the cup must touch again to count again).
    """

    def __init__(self, geom: RobotGeometry):
        self.geom = geom
        self._attached = np.zeros(6, dtype=bool)
        self._bounds = {}  # q_steps shape -> (lower, upper) broadcast to it

    def _bounds_for(self, shape) -> tuple[np.ndarray, np.ndarray]:
        """The joint bounds broadcast to ``shape`` (kept per shape): the same values, but
        arithmetic on arrays of one shape runs as one loop, where broadcasting the (4,)
        bounds runs one per leg and step."""
        b = self._bounds.get(shape)
        if b is None:
            lo, hi = self.geom.joint_bounds
            b = (np.broadcast_to(lo, shape).copy(), np.broadcast_to(hi, shape).copy())
            self._bounds[shape] = b
        return b

    def reset(self) -> None:
        self._attached[:] = False

    def check(self, q_steps: np.ndarray, suction: np.ndarray, contacts) -> TickChecks:
        """Checks of one tick.

        Args:
            q_steps: (n_steps, 6, 4) [rad] measured joints after every physics step
                (the kinematic model: its one configuration per tick).
            suction: (6,) cup commands held over the tick.
            contacts: (6,) bool, cups touching at the tick's end (None: no contact model,
                no detachment check).
        """
        # The signed excess over the nearer bound (limit_excess before its clip at 0), flat:
        # one reduction gives the largest; only a tick with one over the tolerance needs
        # the count (a NaN fails the comparison and is counted as limit_excess does).
        q = np.asarray(q_steps, dtype=float)
        lo, hi = self._bounds_for(q.shape)
        over = np.maximum(q - hi, lo - q).reshape(-1)
        top = float(over.max())
        viol = 0 if top <= LIMIT_TOLERANCE else int(np.count_nonzero(over > LIMIT_TOLERANCE))
        max_stretch = float(horizontal_stretch(q, self.geom).reshape(-1).max())
        legs = ()
        if contacts is not None:
            on = suction > 0.5
            lost = on & self._attached & ~contacts
            # attached from now on: commanded on and touching (a cup that was attached and
            # still touches, or touches now; a lost one does not touch)
            self._attached = on & contacts
            if lost.any():
                legs = tuple(int(j) + 1 for j in np.flatnonzero(lost))
        return TickChecks(
            violations=viol, max_excess=max(top, 0.0), max_stretch=max_stretch, detached_legs=legs
        )


@dataclasses.dataclass
class SpeedChecks:
    """The servo-speed check of one control tick (every physics step inside it)."""

    over: int  # joint-steps faster than their servo's no-load speed
    max_ratio: float  # [-] largest |joint rate| / no-load speed in this tick


def speed_check(qd_steps: np.ndarray, no_load_speeds) -> SpeedChecks:
    """Joint rates against the servos' no-load speeds (no real servo moves faster).

    Args:
        qd_steps: (n_steps, 6, 4) [rad/s] measured joint rates after every physics step
            (the kinematic model: one difference quotient per tick).
        no_load_speeds: (4,) [rad/s] of the joint kinds q1..q4 (or (6, 4), or already
            broadcast to the shape of ``qd_steps``: the same arithmetic, in one loop).
    """
    ratio = np.abs(np.asarray(qd_steps, dtype=float)) / np.asarray(no_load_speeds, dtype=float)
    top = float(ratio.reshape(-1).max())
    # only a tick with a ratio over 1 (or a NaN) needs the count
    over = 0 if top <= 1.0 else int(np.count_nonzero(ratio > 1.0))
    return SpeedChecks(over=over, max_ratio=top)
