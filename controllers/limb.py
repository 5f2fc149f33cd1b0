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

from controllers.geometry import TRIPOD_A as TRIPOD_A_IDX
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


@dataclasses.dataclass(frozen=True)
class PeriodState:
    """Where the gait stands inside a stride period, in the period's start frame Sigma_{i-1}.

    The paper's constraint (Eq. 8-11) assumes every foot at p0 when the period starts
    and a stride that does not change during the period. The MPC changes the stride
    every control step, so a stance foot latched earlier need no longer be where Eq. 8
    puts it. This state lets :class:`PeriodLimbKernel` evaluate the same stretch and yaw
    functions on the configurations that are really still ahead.
    """

    gamma: float  # [-] Gamma_B now
    body: np.ndarray  # (3,) planned body pose now, in Sigma_{i-1} [m, m, rad]
    footholds: np.ndarray  # (6, 2) latched footholds in Sigma_{i-1} [m]
    first_half: bool  # tripod A swinging (tau < T/2)
    a_landed: bool  # tripod A has touched down (second half)

    @classmethod
    def period_start(cls, geom: RobotGeometry) -> PeriodState:
        """The paper's assumption: period start, every foot at p0 (reduces to Eq. 8)."""
        return cls(
            gamma=0.0,
            body=np.zeros(3),
            footholds=geom.nominal_foot_in_body[:, :2].copy(),
            first_half=True,
            a_landed=False,
        )


class PeriodLimbKernel:
    """The 12 limb functions on the configurations still ahead in the period.

    With the body following Eq. 3 (a straight line for a constant stride), from the
    planned pose ``b`` at ``Gamma_c`` the body is at ``B(G) = b + (G - Gamma_c) v(u)``,
    ``v = [S_l cos(phi), S_l sin(phi), S_z]``, ``phi = Psi + b_theta - Gamma_c S_z``.
    Rows, per leg (same order and bounds as :func:`limb_constraints`):

    * tripod A before its touch-down: its end foothold (p0 at ``B(1)``) seen from the
      body at touch-down ``B(max(Gamma_c, 1/2))``;
    * tripod A after touch-down: its latched foothold seen from the body at ``B(1)``;
    * tripod B in the first half: its latched foothold seen from ``B(1/2)``;
    * tripod B in the second half: nominal at the end (constant, always feasible).

    At a period start with every foot at p0 this is exactly Eq. 8-11 (tested). Between
    the instants named the foot-to-hip distance moves along a segment, so its extremes
    are these ends. Same interface as the MPC's kernels: ``values(u)`` and
    ``with_jacobian(u)`` for ``u`` of shape (3,) or (N, 3).
    """

    def __init__(self, geom: RobotGeometry, state: PeriodState):
        self.geom = geom
        self.state = state
        a = np.zeros(6, dtype=bool)
        a[list(TRIPOD_A_IDX)] = True
        g = float(state.gamma)
        fixed = ~a if not state.first_half else np.zeros(6, dtype=bool)
        if state.first_half:
            target = np.where(a, max(g, 0.5), 0.5)
            end_foot = a.copy()
        elif not state.a_landed:
            target = np.where(a, max(g, 0.5), 1.0)
            end_foot = a.copy()
        else:
            target = np.full(6, 1.0)
            end_foot = np.zeros(6, dtype=bool)
        self._fixed = fixed
        self._tau = target - g  # [-] Gamma ahead of now, per leg
        self._tau_end = 1.0 - g
        self._end = end_foot
        self._g = g
        self._b = np.asarray(state.body, dtype=float).reshape(3)
        self._f = np.asarray(state.footholds, dtype=float).reshape(6, 2)
        self._p0 = geom.nominal_foot_in_body[:, :2]
        self._hip = geom.hip_in_body[:, :2]
        self._alpha = geom.alpha
        nominal = self._p0 - self._hip
        self._d_fixed = nominal

    def _eval(self, u, jac: bool):
        u = np.asarray(u, dtype=float)
        one = u.ndim == 1
        u = u.reshape(-1, 3)
        s_l, psi, s_z = u[:, 0:1], u[:, 1:2], u[:, 2:3]  # (N, 1)
        b = self._b
        phi = psi + b[2] - self._g * s_z
        cp, sp = np.cos(phi), np.sin(phi)
        v = np.concatenate([s_l * cp, s_l * sp, s_z], axis=1)  # (N, 3)
        tau = self._tau[None, :]  # (1, 6)
        m_x = b[0] + tau * v[:, 0:1]
        m_y = b[1] + tau * v[:, 1:2]
        m_t = b[2] + tau * v[:, 2:3]  # (N, 6)
        te = self._tau_end
        e_t = b[2] + te * v[:, 2:3]  # (N, 1)
        ce, se = np.cos(e_t), np.sin(e_t)
        rp_x = ce * self._p0[:, 0] - se * self._p0[:, 1]  # Rz(E_theta) p0, (N, 6)
        rp_y = se * self._p0[:, 0] + ce * self._p0[:, 1]
        ef_x = b[0] + te * v[:, 0:1] + rp_x
        ef_y = b[1] + te * v[:, 1:2] + rp_y
        f_x = np.where(self._end, ef_x, self._f[:, 0])
        f_y = np.where(self._end, ef_y, self._f[:, 1])
        cm, sm = np.cos(m_t), np.sin(m_t)
        rx, ry = f_x - m_x, f_y - m_y
        w_x = cm * rx + sm * ry
        w_y = -sm * rx + cm * ry
        d_x = np.where(self._fixed, self._d_fixed[:, 0], w_x - self._hip[:, 0])
        d_y = np.where(self._fixed, self._d_fixed[:, 1], w_y - self._hip[:, 1])
        ls = np.hypot(d_x, d_y)
        q1 = np.arctan2(d_y, d_x) - self._alpha
        q1 = (q1 + np.pi) % (2.0 * np.pi) - np.pi
        g = np.concatenate([ls, q1], axis=1)
        if not jac:
            return g[0] if one else g
        # dv/du, (N, 3 [v comps], 3 [u comps])
        dv = np.zeros((u.shape[0], 3, 3))
        dv[:, 0, 0] = cp[:, 0]
        dv[:, 1, 0] = sp[:, 0]
        dv[:, 0, 1] = -(s_l * sp)[:, 0]
        dv[:, 1, 1] = (s_l * cp)[:, 0]
        dv[:, 0, 2] = (s_l * sp)[:, 0] * self._g
        dv[:, 1, 2] = -(s_l * cp)[:, 0] * self._g
        dv[:, 2, 2] = 1.0
        t6 = self._tau[None, :, None]  # (1, 6, 1)
        dm_x = t6 * dv[:, None, 0, :]  # (N, 6, 3)
        dm_y = t6 * dv[:, None, 1, :]
        dm_t = t6 * dv[:, None, 2, :]
        # end foothold derivative: te * (dv_xy + J Rz(E) p0 dv_theta)
        def_x = te * (dv[:, None, 0, :] - rp_y[:, :, None] * dv[:, None, 2, :])
        def_y = te * (dv[:, None, 1, :] + rp_x[:, :, None] * dv[:, None, 2, :])
        endm = self._end[None, :, None]
        df_x = np.where(endm, def_x, 0.0)
        df_y = np.where(endm, def_y, 0.0)
        gx, gy = df_x - dm_x, df_y - dm_y
        cm3, sm3 = cm[:, :, None], sm[:, :, None]
        dw_x = cm3 * gx + sm3 * gy + w_y[:, :, None] * dm_t
        dw_y = -sm3 * gx + cm3 * gy - w_x[:, :, None] * dm_t
        fixed = self._fixed[None, :, None]
        dw_x = np.where(fixed, 0.0, dw_x)
        dw_y = np.where(fixed, 0.0, dw_y)
        dx, dy = d_x[:, :, None], d_y[:, :, None]
        l3 = ls[:, :, None]
        dls = (dx * dw_x + dy * dw_y) / l3
        dq1 = (dx * dw_y - dy * dw_x) / (l3 * l3)
        jacm = np.concatenate([dls, dq1], axis=1)
        if one:
            return g[0], jacm[0]
        return g, jacm

    def values(self, u) -> np.ndarray:
        """g(u) = [L_s,1..6, q1,1..6], shape (12,) or (N, 12)."""
        return self._eval(u, jac=False)

    def with_jacobian(self, u):
        """``(g, dg/du)`` with shapes (N, 12) and (N, 12, 3) (or unbatched)."""
        return self._eval(u, jac=True)
