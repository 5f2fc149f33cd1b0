"""Discretised error model and condensed prediction of the MPC (Sec. 3.2, Eq. 12-13).

Eq. 12 discretises the error model of Eq. 4 with the sampling time t_s:

    xi_{k+1} = G_k xi_k + H_k upsilon_k,   G_k = I + t_s A_k,   H_k = t_s B_k.

With G and H frozen over the prediction horizon N_p, and the decision variable the
increments ``Delta upsilon_{k+n-1}`` (n = 1..N_c, held after the control horizon:
``upsilon_{k+l} = upsilon_{k-1} + sum_{n <= min(l+1, N_c)} Delta upsilon_{k+n-1}``), the
stacked prediction ``xi~ = [xi_{k+1}; ...; xi_{k+N_p}]`` is (Eq. 13)

    xi~ = G~ xi_k + h~ upsilon_{k-1} + H~ Delta upsilon~,

block (m; 1) of G~ = G^m, block (m; n) of H~ = sum_{l=n..m} G^{m-l} H = S_{m-n+1} H for
n <= m (0 otherwise), with ``S_p = sum_{j=0}^{p-1} G^j``, and h~ = first block column
of H~. Everything is built with batched numpy operations: the powers of G by
repeated doubling (log2 N_p batched products), the partial sums by a cumulative sum
and H~ by one fancy-indexing gather — no Python loop over the N_p x N_c blocks. When
``N = G - I`` is nilpotent of order 2 (the error model of Eq. 4: A has only its third
column, with A_33 = 0, so A^2 = 0 exactly), ``G^m = I + m N`` and
``S_p H = p H + p (p - 1) / 2 N H`` in closed form, which skips the powers.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np


def discretise(A, B, ts: float):
    """Eq. 12: forward-Euler discretisation ``G = I + t_s A``, ``H = t_s B``.

    Args:
        A: ``[..., nx, nx]`` continuous state matrix.
        B: ``[..., nx, nu]`` continuous input matrix.
        ts: sampling time t_s [s].

    Returns:
        ``(G, H)`` with the shapes of ``A`` and ``B``.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    return _eye(A.shape[-1]) + ts * A, ts * B


def matrix_powers(G, n: int) -> np.ndarray:
    """``[G^0, G^1, ..., G^n]`` as an array ``(n + 1, nx, nx)``, by repeated doubling.

    ``G^{k+j} = G^j G^k`` fills the block ``k+1 .. 2k`` from the block ``1 .. k`` with one
    batched product, so only ``ceil(log2 n)`` numpy calls are made.
    """
    G = np.asarray(G, dtype=float)
    nx = G.shape[-1]
    pw = np.empty((n + 1, nx, nx))
    pw[0] = np.eye(nx)
    if n >= 1:
        pw[1] = G
    k = 1
    while k < n:
        m = min(k, n - k)
        np.matmul(pw[1 : 1 + m], pw[k], out=pw[k + 1 : k + 1 + m])
        k += m
    return pw


@dataclasses.dataclass(frozen=True)
class CondensedPrediction:
    """The matrices of Eq. 13 for one (G, H) pair.

    Attributes:
        g_tilde: ``(N_p nx, nx)`` G~, block m = G^m.
        h_tilde: ``(N_p nx, nu)`` h~, the first block column of H~.
        H_tilde: ``(N_p nx, N_c nu)`` H~.
    """

    g_tilde: np.ndarray
    h_tilde: np.ndarray
    H_tilde: np.ndarray

    @property
    def n_p(self) -> int:
        """Prediction horizon N_p."""
        return self.g_tilde.shape[0] // self.g_tilde.shape[1]

    def predict(self, xi, upsilon_prev, delta) -> np.ndarray:
        """Eq. 13: the stacked predicted errors ``(N_p nx,)`` for increments ``delta``.

        Args:
            xi: current error xi_k ``(nx,)``.
            upsilon_prev: previous stride correction upsilon_{k-1} ``(nu,)``.
            delta: increments ``(N_c nu,)`` (or ``(N_c, nu)``).
        """
        delta = np.asarray(delta, dtype=float).reshape(-1)
        return self.g_tilde @ xi + self.h_tilde @ upsilon_prev + self.H_tilde @ delta


def condense(G, H, n_p: int, n_c: int) -> CondensedPrediction:
    """Eq. 13: build G~, h~, H~ for prediction horizon ``n_p`` and control horizon ``n_c``.

    Args:
        G: ``(nx, nx)`` discrete state matrix (frozen over the horizon).
        H: ``(nx, nu)`` discrete input matrix.
        n_p: prediction horizon N_p >= 1.
        n_c: control horizon, 1 <= N_c <= N_p.

    Returns:
        The :class:`CondensedPrediction`.
    """
    G = np.asarray(G, dtype=float)
    H = np.asarray(H, dtype=float)
    nx, nu = H.shape
    steps, idx = _horizon_indices(n_p, n_c)
    cz = np.zeros((n_p + 1, nx, nu))  # cz[p] = S_p H (p = 1..Np); cz[0] = 0 for n > m
    N = G - _eye(nx)
    if not (N @ N).any():  # G^m = I + m N exactly
        sp = steps[:, None, None]
        g_pow = _eye(nx) + sp * N
        cz[1:] = sp * H + (0.5 * sp * (sp - 1.0)) * (N @ H)
    else:
        pw = matrix_powers(G, n_p)  # G^0 .. G^Np
        g_pow = pw[1:]
        np.matmul(np.cumsum(pw[:n_p], axis=0), H, out=cz[1:])
    H_tilde = cz[idx].transpose(0, 2, 1, 3).reshape(n_p * nx, n_c * nu)
    return CondensedPrediction(
        g_tilde=g_pow.reshape(n_p * nx, nx),
        h_tilde=cz[1:].reshape(n_p * nx, nu),
        H_tilde=H_tilde,
    )


@functools.lru_cache(maxsize=8)
def _eye(n: int) -> np.ndarray:
    """Read-only identity matrix (cached)."""
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


@functools.lru_cache(maxsize=16)
def _horizon_indices(n_p: int, n_c: int):
    """``(p = 1..N_p as floats, idx[m-1, n-1] = max(m - n + 1, 0))`` (read-only arrays)."""
    m = np.arange(1, n_p + 1)[:, None]
    n = np.arange(1, n_c + 1)[None, :]
    steps = np.arange(1, n_p + 1, dtype=float)
    idx = np.maximum(m - n + 1, 0)
    steps.flags.writeable = False
    idx.flags.writeable = False
    return steps, idx


class NilpotentCost:
    """The QP terms of Eq. 14 in closed form when ``N = G - I`` has ``N^2 = 0``.

    With ``G^p = I + p N`` and ``S_p H = p K1 + c_p K2`` (``K1 = H``, ``K2 = N H``,
    ``c_p = p (p - 1) / 2``), block (p; n) of H~ is ``a K1 + c(a) K2`` with
    ``a = max(p - n + 1, 0)``, and the free response is
    ``e0_p = xi + p (N xi + K1 upsilon) + c_p K2 upsilon``. Hence, with ``Q`` the
    diagonal weight of one step,

        H~^T Q~ H~ = sum_{k, l in {1, 2}} S_kl (x) K_k^T Q K_l,
        (H~^T Q~ e0)_n = K1^T Q (A0_n xi + A1_n v1 + A2_n v2) + K2^T Q (C0_n xi + ...),

    ``v1 = N xi + K1 upsilon``, ``v2 = K2 upsilon``, where the S, A and C are sums over
    the horizon of products of the scalar sequences above; they depend only on N_p and
    N_c and are computed once. A step then costs a few 3x3 products instead of the
    (3 N_p x 3 N_c) matrices of :func:`condense` (same values, tested against it).
    """

    def __init__(self, n_p: int, n_c: int, q_weight):
        p = np.arange(1, n_p + 1, dtype=float)[:, None]  # (N_p, 1)
        n = np.arange(1, n_c + 1, dtype=float)[None, :]  # (1, N_c)
        a = np.maximum(p - n + 1.0, 0.0)  # (N_p, N_c)
        c = 0.5 * a * (a - 1.0)
        coef = np.stack([a, c])  # (2, N_p, N_c): the weights of K1 and K2
        # s[k, l, n1, n2] = sum_p coef[k, p, n1] coef[l, p, n2], as (4, N_c^2)
        s4 = np.einsum("kpi,lpj->klij", coef, coef).reshape(4, n_c * n_c)
        self._s4t = np.ascontiguousarray(s4.T)  # (N_c^2, 4)
        cp = 0.5 * p * (p - 1.0)
        seq = np.stack([np.ones_like(p[:, 0]), p[:, 0], cp[:, 0]])  # (3, N_p): xi, v1, v2
        # w[k, n, r] = sum_p coef[k, p, n] seq[r, p], as (2 N_c, 3)
        self._w = np.einsum("kpn,rp->knr", coef, seq).reshape(2 * n_c, 3)
        self._q = np.asarray(q_weight, dtype=float).reshape(-1, 1)
        self._n = 3 * n_c
        self._nc = n_c
        self._kc = np.empty((3, 6))  # [K1 K2]
        self._v = np.empty((3, 3))

    def terms(self, G, H, xi, upsilon_prev):
        """``(H~^T Q~ H~, H~^T Q~ e0)`` for (G, H), or ``None`` when ``(G - I)^2 != 0``."""
        G = np.asarray(G, dtype=float)
        H = np.asarray(H, dtype=float)
        N = G - _eye(3)
        if np.count_nonzero(N @ N):  # (N^2 != 0).any(), without a reduction's overhead
            return None
        nc = self._nc
        kc = self._kc
        kc[:, :3] = H
        kc[:, 3:] = N @ H
        qkc = self._q * kc  # Q [K1 K2]
        t = kc.T @ qkc  # blocks K_k^T Q K_l, (6, 6)
        t4 = t.reshape(2, 3, 2, 3).transpose(0, 2, 1, 3).reshape(4, 9)
        hqh = (self._s4t @ t4).reshape(nc, nc, 3, 3).transpose(0, 2, 1, 3).reshape(self._n, self._n)
        v = self._v  # rows xi, v1, v2 (overwritten at every call)
        v[0] = xi
        v[1] = N @ xi + H @ upsilon_prev
        v[2] = kc[:, 3:] @ upsilon_prev
        y = (self._w @ v).reshape(2, nc, 3)  # sum_p coef_k(p, n) e0_p
        hqe = (y[0] @ qkc[:, :3] + y[1] @ qkc[:, 3:]).reshape(self._n)
        return hqh, hqe
