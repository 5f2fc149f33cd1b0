"""Stretch and yaw constraints of the limbs for the tripod gait (Sec. 3.1, Eq. 5-11).

At the semi-period configuration {O_m} the stance tripod still stands where it stood
at the start {O_s}, and the swing tripod already stands where it will stand at the
end {O_e}, every foot at its nominal position p0 in the start/end frames. With
``s = S_z/2``, ``c = S_l/2``, ``beta = Psi - S_z/2`` the transforms of Eq. 6-7 give

    p_f = Rot(lambda s) p0 + lambda c [cos beta, sin beta]

with lambda = +1 for the swing tripod and -1 for the stance tripod.

Note on Eq. 8 as printed: it writes the translation term ``+ c [cos beta, sin beta]``
for both roles. Carrying out the inverse transform of Eq. 6 for the stance foot gives
``- c [cos beta, sin beta]`` (a stance foot moves backward relative to a body that
moves forward). This module follows Eq. 6-7, which the printed Eq. 8 is said to
unify; tests check it against the homogeneous transforms themselves.

Which tripod is "swing" at the semi-period is the one that swings in the first half
of the period (tripod A = legs 1, 3, 5; :data:`controllers.geometry.TRIPOD_A`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from controllers.geometry import RobotGeometry


def semi_period_feet(u, geom: RobotGeometry, lam=None):
    """Eq. 6-8: horizontal foot positions in {O_m}, ``u[..., 3]`` -> ``[..., 6, 2]``."""
    u = np.asarray(u, dtype=float)
    lam = geom.tripod_sign if lam is None else np.asarray(lam, dtype=float)
    s_l, psi, s_z = u[..., 0:1], u[..., 1:2], u[..., 2:3]
    p0 = geom.nominal_foot_in_body
    s = lam * s_z / 2.0
    cs, sn = np.cos(s), np.sin(s)
    beta = psi - s_z / 2.0
    px = p0[:, 0] * cs - p0[:, 1] * sn + lam * (s_l / 2.0) * np.cos(beta)
    py = p0[:, 0] * sn + p0[:, 1] * cs + lam * (s_l / 2.0) * np.sin(beta)
    return np.stack([px, py], axis=-1)


def stretch_yaw(u, geom: RobotGeometry, jacobian: bool = False, lam=None):
    """Eq. 9-11: stretch L_s,j and yaw q1,j of every leg at the semi-period.

    Args:
        u: stride ``[..., 3]``.
        geom: robot geometry.
        jacobian: also return the analytic Jacobians d/du.
        lam: per-leg roles (default: :attr:`RobotGeometry.tripod_sign`).

    Returns:
        ``(L_s, q1)`` of shape ``[..., 6]``; with ``jacobian`` also
        ``(dL_s/du, dq1/du)`` of shape ``[..., 6, 3]``. q1 is wrapped to [-pi, pi).
    """
    u = np.asarray(u, dtype=float)
    lam = geom.tripod_sign if lam is None else np.asarray(lam, dtype=float)
    feet = semi_period_feet(u, geom, lam)
    d = feet - geom.hip_in_body[:, :2]
    ls = np.hypot(d[..., 0], d[..., 1])
    q1 = np.arctan2(d[..., 1], d[..., 0]) - geom.alpha
    q1 = (q1 + np.pi) % (2.0 * np.pi) - np.pi
    if not jacobian:
        return ls, q1
    s_l, psi, s_z = u[..., 0:1], u[..., 1:2], u[..., 2:3]
    p0 = geom.nominal_foot_in_body
    s = lam * s_z / 2.0
    cs, sn = np.cos(s), np.sin(s)
    beta = psi - s_z / 2.0
    cb, sb = np.cos(beta), np.sin(beta)
    # Rot(s) p0 and its derivative d/dS_z = (lam/2) * J Rot(s) p0, J = rot(+90 deg).
    rx = p0[:, 0] * cs - p0[:, 1] * sn
    ry = p0[:, 0] * sn + p0[:, 1] * cs
    dp_dsl = np.stack([lam * 0.5 * cb, lam * 0.5 * sb], axis=-1)
    dp_dpsi = np.stack([-lam * (s_l / 2.0) * sb, lam * (s_l / 2.0) * cb], axis=-1)
    dp_dsz = np.stack(
        [
            -(lam / 2.0) * ry + lam * (s_l / 2.0) * sb * 0.5,
            (lam / 2.0) * rx - lam * (s_l / 2.0) * cb * 0.5,
        ],
        axis=-1,
    )
    dp = np.stack([dp_dsl, dp_dpsi, dp_dsz], axis=-1)  # [..., 6, 2, 3]
    dls = (d[..., 0:1] * dp[..., 0, :] + d[..., 1:2] * dp[..., 1, :]) / ls[..., None]
    dq1 = (d[..., 0:1] * dp[..., 1, :] - d[..., 1:2] * dp[..., 0, :]) / (ls**2)[..., None]
    return ls, q1, dls, dq1


@dataclasses.dataclass(frozen=True)
class LimbBounds:
    """Bounds of the 12 limb constraints, ordered [L_s,1..6, q1,1..6]."""

    lower: np.ndarray  # (12,) [m | rad]
    upper: np.ndarray  # (12,)

    @classmethod
    def from_geometry(
        cls, geom: RobotGeometry, stretch_max: float | None = None, yaw_margin: float = 0.0
    ) -> LimbBounds:
        """Eq. 10-11: ``0 <= L_s <= S_hor,max`` and ``q1 in [q1,min, q1,max]``.

        ``stretch_max`` (default S_hor,max) and ``yaw_margin`` [rad] let a user keep
        the constraints a margin inside the structural limits.
        """
        smax = geom.s_hor_max if stretch_max is None else stretch_max
        lo = np.concatenate([np.zeros(6), np.full(6, geom.joint_lower[0] + yaw_margin)])
        hi = np.concatenate([np.full(6, smax), np.full(6, geom.joint_upper[0] - yaw_margin)])
        return cls(lower=lo, upper=hi)


def limb_constraints(u, geom: RobotGeometry, jacobian: bool = True, lam=None):
    """The 12 limb constraint functions g(u) = [L_s,1..6, q1,1..6] (and dg/du, (12, 3))."""
    if not jacobian:
        ls, q1 = stretch_yaw(u, geom, lam=lam)
        return np.concatenate([ls, q1], axis=-1)
    ls, q1, dls, dq1 = stretch_yaw(u, geom, jacobian=True, lam=lam)
    return np.concatenate([ls, q1], axis=-1), np.concatenate([dls, dq1], axis=-2)
