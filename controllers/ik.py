"""Inverse kinematics of the 4-DOF legs, and the explicit joint-limit safety layer.

Conventions are those of :mod:`controllers.geometry`. For a foot target ``p`` in the
body frame, leg j is solved in closed form:

* Joint 1 points the leg plane at the foot: ``q1 = wrap(atan2(rel_y, rel_x) - alpha_j)``
  with ``rel = p - hip_j`` (horizontal part). The radial coordinate of the foot in the
  leg plane is then ``rho = |rel| >= 0``: the solver keeps the foot in front of the
  joint-1 axis (the branch of every configuration with ``rho > 0``); a foot behind the
  axis gives a q1 beyond its range, which is reported, never flipped by pi.
* The cup is kept perpendicular to the support surface (assumed parallel to the body
  plane), i.e. ``phi4 = q2 + q3 + q4 = 0``, so the ankle (joint 4) is ``L4`` above the
  foot: ``(rho_a, z_a) = (rho, z + L4)``.
* With ``d`` the distance from joint 2 (at ``(L1, 0)`` in the leg plane) to the ankle,
  ``d^2 = L2^2 + L3^2 + 2 L2 L3 sin q3``; the knee branch is
  ``q3 = asin((d^2 - L2^2 - L3^2) / (2 L2 L3))`` in ``[-pi/2, pi/2]`` (it contains the
  whole range of joint 3), and
  ``q2 = atan2(z_a, rho_a - L1) - atan2(-L3 cos q3, L2 + L3 sin q3)``,
  ``q4 = -(q2 + q3)``.

Unreachable targets (``d`` outside ``[|L2 - L3|, L2 + L3]``) get the closest reachable
configuration: ``sin q3`` is clipped to ``[-1, 1]`` and the ankle placed on the ray from
joint 2 towards the requested ankle, ignoring joint limits. The leg is flagged and
``reach_excess`` holds the distance [m] between the requested and the reached foot.
Joint limits are not applied by the solver: :attr:`IkResult.in_range` and
:attr:`IkResult.range_excess` report them, and :func:`clamp_to_limits` is the separate
safety layer that clamps commands into the ranges and counts each clamp.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.exceptions import WelchError
from controllers.frames import wrap_angle
from controllers.geometry import N_LEGS, RobotGeometry


class KinematicsError(WelchError):
    """A kinematics routine got input it cannot interpret (wrong shape, not finite)."""


@dataclasses.dataclass(frozen=True)
class IkResult:
    """Solution of :func:`leg_ik` for feet of shape ``(..., 6, 3)``."""

    q: np.ndarray  # (..., 6, 4) [rad] joint angles, finite always (not clamped)
    reachable: np.ndarray  # (..., 6) bool: the requested foot is within the leg's reach
    reach_excess: np.ndarray  # (..., 6) [m] requested-to-reached foot distance (0 if reachable)
    in_range: np.ndarray  # (..., 6) bool: all four joints within their limits
    range_excess: np.ndarray  # (..., 6, 4) [rad] > 0 above the upper limit, < 0 below the lower

    @property
    def ok(self) -> np.ndarray:
        """(..., 6) bool: reachable and within every joint range."""
        return self.reachable & self.in_range


def joint_range_excess(q, geom: RobotGeometry) -> np.ndarray:
    """Signed excess of joint angles over their limits, ``q[..., 6, 4]`` -> ``[..., 6, 4]``.

    Positive by how much a joint is above its upper limit, negative by how much it is
    below its lower limit, zero inside the range [rad].
    """
    q = np.asarray(q, dtype=float)
    lo, hi = geom.joint_bounds
    # q minus q clamped into the range: the bits of max(q - hi, 0) + min(q - lo, 0) for
    # every q (inside the range both are +0), in three array operations instead of five.
    return q - np.minimum(np.maximum(q, lo), hi)


def leg_ik(foot_in_body, geom: RobotGeometry) -> IkResult:
    """Closed-form IK of all legs, cup perpendicular to the support (module docstring).

    Args:
        foot_in_body: foot (cup face) targets in the body frame [m], shape ``(..., 6, 3)``;
            any leading dimensions (e.g. time) are solved at once.
        geom: robot geometry.

    Returns:
        :class:`IkResult`; ``geom.foot_in_body(result.q)`` equals the target wherever
        ``result.reachable`` holds.

    Raises:
        KinematicsError: the targets are not of shape ``(..., 6, 3)`` or not finite.
    """
    p = np.asarray(foot_in_body, dtype=float)
    if p.ndim < 2 or p.shape[-2:] != (N_LEGS, 3):
        raise KinematicsError(
            f"controllers/ik.py: foot_in_body has shape {p.shape}, allowed (..., 6, 3)"
        )
    if not np.isfinite(p).all():
        raise KinematicsError("controllers/ik.py: foot_in_body holds non-finite values")
    l1, l2, l3, l4 = geom.l1, geom.l2, geom.l3, geom.l4
    hip = geom.hip_in_body
    rel_x = p[..., 0] - hip[:, 0]
    rel_y = p[..., 1] - hip[:, 1]
    q1 = wrap_angle(np.arctan2(rel_y, rel_x) - geom.alpha)
    # Ankle relative to joint 2 in the leg plane.
    ax = np.hypot(rel_x, rel_y) - l1
    az = p[..., 2] + l4
    d = np.hypot(ax, az)
    d_max = l2 + l3
    d_min = abs(l2 - l3)
    reach_excess = np.maximum(d - d_max, 0.0) + np.maximum(d_min - d, 0.0)
    reachable = reach_excess == 0.0
    s3 = np.minimum(np.maximum((d * d - l2 * l2 - l3 * l3) / (2.0 * l2 * l3), -1.0), 1.0)
    q3 = np.arcsin(s3)
    c3 = np.sqrt(1.0 - s3 * s3)
    q2 = wrap_angle(np.arctan2(az, ax) - np.arctan2(-l3 * c3, l2 + l3 * s3))
    q4 = -(q2 + q3)
    q = np.empty(q1.shape + (4,))
    q[..., 0], q[..., 1], q[..., 2], q[..., 3] = q1, q2, q3, q4
    excess = joint_range_excess(q, geom)
    in_range = ~excess.any(axis=-1)
    return IkResult(
        q=q,
        reachable=reachable,
        reach_excess=reach_excess,
        in_range=in_range,
        range_excess=excess,
    )


def clamp_to_limits(q, geom: RobotGeometry) -> tuple[np.ndarray, int]:
    """Safety layer: clamp joint commands into their ranges and count the clamps.

    Args:
        q: joint commands [rad], shape ``(..., 6, 4)``.
        geom: robot geometry (ranges of joints 1..4).

    Returns:
        ``(q_clamped, n_clamped)``: the commands inside ``[joint_lower, joint_upper]`` and
        the number of joint values that had to be moved (each joint of each leg at each
        leading index counts once).
    """
    q = np.asarray(q, dtype=float)
    lo, hi = geom.joint_bounds
    q_clamped = np.minimum(np.maximum(q, lo), hi)  # np.clip's values, without its overhead
    n_clamped = int(np.count_nonzero(q_clamped != q))
    return q_clamped, n_clamped
