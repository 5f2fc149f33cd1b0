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
        self._bc = self._b[0] + 1j * self._b[1]
        self._fc = self._f[:, 0] + 1j * self._f[:, 1]
        self._p0c = self._p0[:, 0] + 1j * self._p0[:, 1]
        self._hipc = self._hip[:, 0] + 1j * self._hip[:, 1]
        self._d_fixed_c = nominal[:, 0] + 1j * nominal[:, 1]

    def _eval(self, u, jac: bool):
        # Horizontal vectors as complex numbers: a rotation by a is a product by e^{ia}.
        u = np.asarray(u, dtype=float)
        one = u.ndim == 1
        u = u.reshape(-1, 3)
        s_l, psi, s_z = u[:, 0:1], u[:, 1:2], u[:, 2:3]  # (N, 1)
        g = self._g
        e_phi = np.exp(1j * (psi + self._b[2] - g * s_z))
        v = s_l * e_phi  # body translation per unit Gamma, (N, 1)
        tau = self._tau  # (6,)
        m = self._bc + tau * v  # body position at the instant of each leg's row, (N, 6)
        m_t = self._b[2] + tau * s_z  # its heading
        te = self._tau_end
        rp = np.exp(1j * (self._b[2] + te * s_z)) * self._p0c  # Rot(E_theta) p0, (N, 6)
        f = np.where(self._end, self._bc + te * v + rp, self._fc)
        rot_m = np.exp(-1j * m_t)
        w = rot_m * (f - m)
        d = np.where(self._fixed, self._d_fixed_c, w - self._hipc)
        ls = np.abs(d)
        q1 = np.angle(d) - self._alpha
        q1 = (q1 + np.pi) % (2.0 * np.pi) - np.pi
        out = np.concatenate([ls, q1], axis=1)
        if not jac:
            return out[0] if one else out
        n = u.shape[0]
        dv = np.empty((n, 1, 3), dtype=complex)  # dv/du
        dv[:, 0, 0] = e_phi[:, 0]
        dv[:, 0, 1] = 1j * v[:, 0]
        dv[:, 0, 2] = -1j * g * v[:, 0]
        t3 = tau[None, :, None]
        dm = t3 * dv  # (N, 6, 3)
        df = np.where(self._end[None, :, None], te * dv, 0.0)
        df[..., 2] += np.where(self._end, te * 1j * rp, 0.0)
        dw = rot_m[..., None] * (df - dm)
        dw[..., 2] -= 1j * w * tau
        dw = np.where(self._fixed[None, :, None], 0.0, dw)
        c = d.conj()[..., None] * dw
        jacm = np.concatenate([c.real / ls[..., None], c.imag / (ls * ls)[..., None]], axis=1)
        if one:
            return out[0], jacm[0]
        return out, jacm

    def values(self, u) -> np.ndarray:
        """g(u) = [L_s,1..6, q1,1..6], shape (12,) or (N, 12)."""
        return self._eval(u, jac=False)

    def with_jacobian(self, u):
        """``(g, dg/du)`` with shapes (N, 12) and (N, 12, 3) (or unbatched)."""
        return self._eval(u, jac=True)
