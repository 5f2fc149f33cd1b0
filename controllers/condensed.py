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
