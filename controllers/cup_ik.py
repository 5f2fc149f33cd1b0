"""Leg IK with the cup face on a given plane, and the leg's joint points.

:func:`controllers.ik.leg_ik` keeps every cup perpendicular to the body plane (the
support is parallel to it while walking). Across an inside corner a cup must lie flat on
a plane that is tilted to the body: the floor seen from a pitched body, or the wall.
:func:`cup_ik` places the cup face (foot) at a point and turns the cup so that its face
normal is a given unit vector, with the conventions of :mod:`controllers.geometry`:

* joint 1 points the leg plane at the foot, ``q1 = wrap(atan2(rel_y, rel_x) - alpha_j)``
  with ``rel`` the foot's horizontal offset from the hip (the foot in front of the
  joint-1 axis, as in :mod:`controllers.ik`);
* the cup axis (ankle to face, ``-normal``) can only turn in the leg plane (joints 2-4
  are parallel): its out-of-plane part is the *tilt* the cup face keeps to the plane,
  ``asin(|axis . (-sin beta, cos beta, 0)|)``, ``beta = alpha_j + q1``; a flat cup needs
  tilt 0, i.e. the plane's normal in the leg plane;
* in the leg plane (radial rho, normal zeta) the in-plane part of the axis sets
  ``phi4 = q2 + q3 + q4 = atan2(axis_rho, -axis_zeta)``; the ankle is ``L4`` from the
  foot against the axis, joints 2 and 3 reach it as in :mod:`controllers.ik` (the one
  knee branch inside joint 3's range), and ``q4 = phi4 - q2 - q3``.

With ``normal = (0, 0, 1)`` (the body's own support plane) this is
:func:`controllers.ik.leg_ik`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.frames import wrap_angle
from controllers.geometry import N_LEGS, RobotGeometry
from controllers.ik import KinematicsError, joint_range_excess


@dataclasses.dataclass(frozen=True)
class CupIkResult:
    """Solution of :func:`cup_ik` for one leg and targets of shape ``(...)``."""

    q: np.ndarray  # (..., 4) [rad] joint angles of the leg (not clamped)
    reach_excess: np.ndarray  # (...) [m] requested-to-reached ankle distance (0: reached)
    tilt: np.ndarray  # (...) [rad] angle the cup face keeps to the requested plane
    range_excess: np.ndarray  # (..., 4) [rad] > 0 above the upper limit, < 0 below the lower

    def ok(self, tilt_tolerance: float = 1e-9, range_tolerance: float = 1e-9) -> np.ndarray:
        """(...) bool: reached, flat within ``tilt_tolerance`` [rad] and every joint
        within its range (``range_tolerance`` [rad] absorbs rounding at a limit)."""
        in_range = (np.abs(self.range_excess) <= range_tolerance).all(axis=-1)
        return (self.reach_excess == 0.0) & (self.tilt <= tilt_tolerance) & in_range


def cup_ik(foot_in_body, normal_in_body, leg: int, geom: RobotGeometry) -> CupIkResult:
    """IK of leg ``leg`` (0-based) with its cup face at ``foot_in_body`` and normal
    ``normal_in_body`` (the plane's unit normal pointing out of the surface, towards the
    robot), both of shape ``(..., 3)`` in the body frame [m].

    Raises:
        KinematicsError: wrong shapes, non-finite values, a zero normal, or a bad leg.
    """
    p = np.asarray(foot_in_body, dtype=float)
    n = np.asarray(normal_in_body, dtype=float)
    if not 0 <= leg < N_LEGS:
        raise KinematicsError(f"controllers/cup_ik.py: leg {leg} outside 0..{N_LEGS - 1}")
    if p.shape[-1:] != (3,) or n.shape[-1:] != (3,):
        raise KinematicsError(
            f"controllers/cup_ik.py: foot {p.shape} and normal {n.shape}, allowed (..., 3)"
        )
    if not (np.isfinite(p).all() and np.isfinite(n).all()):
        raise KinematicsError("controllers/cup_ik.py: targets hold non-finite values")
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    if (norm < 1e-12).any():
        raise KinematicsError("controllers/cup_ik.py: a plane normal is zero")
    axis = -n / norm  # ankle -> cup face
    alpha = geom.alpha[leg]
    hip = geom.hip_in_body[leg]
    rel_x = p[..., 0] - hip[0]
    rel_y = p[..., 1] - hip[1]
    bearing = np.arctan2(rel_y, rel_x)
    q1 = wrap_angle(bearing - alpha)
    cb, sb = np.cos(bearing), np.sin(bearing)
    axis_rho = axis[..., 0] * cb + axis[..., 1] * sb
    axis_out = -axis[..., 0] * sb + axis[..., 1] * cb
    axis_zeta = axis[..., 2]
    tilt = np.arcsin(np.minimum(np.abs(axis_out), 1.0))
    phi4 = np.arctan2(axis_rho, -axis_zeta)
    l1, l2, l3, l4 = geom.l1, geom.l2, geom.l3, geom.l4
    # Ankle relative to joint 2 in the leg plane: L4 back from the face along the axis
    # turned into the leg plane.
    ax = np.hypot(rel_x, rel_y) - l4 * np.sin(phi4) - l1
    az = p[..., 2] + l4 * np.cos(phi4)
    d = np.hypot(ax, az)
    reach_excess = np.maximum(d - (l2 + l3), 0.0) + np.maximum(abs(l2 - l3) - d, 0.0)
    s3 = np.clip((d * d - l2 * l2 - l3 * l3) / (2.0 * l2 * l3), -1.0, 1.0)
    q3 = np.arcsin(s3)
    c3 = np.sqrt(1.0 - s3 * s3)
    q2 = wrap_angle(np.arctan2(az, ax) - np.arctan2(-l3 * c3, l2 + l3 * s3))
    q4 = wrap_angle(phi4 - q2 - q3)
    q = np.stack(np.broadcast_arrays(q1, q2, q3, q4), axis=-1)
    return CupIkResult(
        q=q, reach_excess=reach_excess, tilt=tilt, range_excess=joint_range_excess(q, geom)
    )


def leg_points_in_body(q, leg: int, geom: RobotGeometry) -> np.ndarray:
    """Joint points of leg ``leg`` (0-based) in the body frame, ``q[..., 4]`` ->
    ``[..., 5, 3]``: joint 1 (hip), joint 2, joint 3, joint 4 (ankle), cup face (foot)."""
    q = np.asarray(q, dtype=float)
    p2 = q[..., 1]
    p3 = p2 + q[..., 2]
    p4 = p3 + q[..., 3]
    zero = np.zeros_like(p2)
    rho = np.stack([zero, zero + geom.l1], -1)
    zeta = np.stack([zero, zero], -1)
    j3 = (geom.l1 + geom.l2 * np.cos(p2), geom.l2 * np.sin(p2))
    j4 = (j3[0] + geom.l3 * np.sin(p3), j3[1] - geom.l3 * np.cos(p3))
    foot = (j4[0] + geom.l4 * np.sin(p4), j4[1] - geom.l4 * np.cos(p4))
    rho = np.concatenate([rho, np.stack([j3[0], j4[0], foot[0]], -1)], -1)
    zeta = np.concatenate([zeta, np.stack([j3[1], j4[1], foot[1]], -1)], -1)
    bearing = (geom.alpha[leg] + q[..., 0])[..., None]
    hip = geom.hip_in_body[leg]
    return np.stack([hip[0] + rho * np.cos(bearing), hip[1] + rho * np.sin(bearing), zeta], axis=-1)


def cup_axis_in_body(q, leg: int, geom: RobotGeometry) -> np.ndarray:
    """Unit vector ankle -> cup face of leg ``leg`` in the body frame, ``q[..., 4]`` ->
    ``[..., 3]`` (minus the face normal)."""
    q = np.asarray(q, dtype=float)
    phi4 = q[..., 1] + q[..., 2] + q[..., 3]
    bearing = geom.alpha[leg] + q[..., 0]
    s = np.sin(phi4)
    return np.stack([s * np.cos(bearing), s * np.sin(bearing), -np.cos(phi4)], axis=-1)
