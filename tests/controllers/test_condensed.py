"""Eq. 12-13: discretisation and condensed prediction against explicit rollouts."""

import numpy as np
import pytest

from controllers.condensed import NilpotentCost, condense, discretise, matrix_powers
from controllers.stride import error_model


def rollout(G, H, xi, upsilon_prev, delta, n_p):
    """Eq. 12 step by step: upsilon_k = upsilon_{k-1} + Delta upsilon_k, held after N_c."""
    delta = np.asarray(delta).reshape(-1, H.shape[1])
    n_c = delta.shape[0]
    xs, x, ups = [], np.array(xi, dtype=float), np.array(upsilon_prev, dtype=float)
    for k in range(n_p):
        if k < n_c:
            ups = ups + delta[k]
        x = G @ x + H @ ups
        xs.append(x)
    return np.concatenate(xs)


@pytest.mark.parametrize(("n_p", "n_c"), [(30, 2), (1, 1), (7, 7), (12, 1), (9, 4)])
def test_condensed_prediction_equals_rollout(n_p, n_c):
    rng = np.random.default_rng(n_p * 100 + n_c)
    for _ in range(5):
        G = np.eye(3) + 0.1 * rng.normal(size=(3, 3))
        H = rng.normal(size=(3, 3))
        xi, ups = rng.normal(size=3), rng.normal(size=3)
        delta = rng.normal(size=3 * n_c)
        pred = condense(G, H, n_p, n_c)
        expected = rollout(G, H, xi, ups, delta, n_p)
        got = pred.predict(xi, ups, delta)
        assert np.max(np.abs(got - expected)) <= 1e-10 * max(1.0, np.max(np.abs(expected)))
        assert pred.n_p == n_p


def test_condensed_blocks_match_definition():
    """Block (m; n) of H~ = sum_{l=n..m} G^{m-l} H, h~ = first block column, G~ = G^m."""
    rng = np.random.default_rng(3)
    G, H = rng.normal(size=(3, 3)) * 0.5, rng.normal(size=(3, 2))
    n_p, n_c = 6, 3
    pred = condense(G, H, n_p, n_c)
    for m in range(1, n_p + 1):
        rows = slice(3 * (m - 1), 3 * m)
        assert np.allclose(pred.g_tilde[rows], np.linalg.matrix_power(G, m), atol=1e-12)
        for n in range(1, n_c + 1):
            block = pred.H_tilde[rows, 2 * (n - 1) : 2 * n]
            ref = sum(
                (np.linalg.matrix_power(G, m - ell) @ H for ell in range(n, m + 1)),
                np.zeros((3, 2)),
            )
            assert np.allclose(block, ref, atol=1e-12)
        assert np.allclose(pred.h_tilde[rows], pred.H_tilde[rows, :2], atol=0)


def test_condensed_with_error_model_matrices():
    """The controller's actual G, H (A nilpotent, Eq. 4) also match the rollout."""
    A, B = error_model(np.array([0.3, -0.2, 0.7]), np.array([0.2, 0.4, -0.3]), 0.35, 0.9)
    G, H = discretise(A, B, 0.01)
    rng = np.random.default_rng(5)
    xi, ups, delta = rng.normal(size=3), rng.normal(size=3), rng.normal(size=6)
    got = condense(G, H, 30, 2).predict(xi, ups, delta)
    assert np.max(np.abs(got - rollout(G, H, xi, ups, delta, 30))) <= 1e-12


def test_discretise_is_forward_euler():
    rng = np.random.default_rng(7)
    A, B = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    G, H = discretise(A, B, 0.01)
    x, u = rng.normal(size=3), rng.normal(size=3)
    assert np.allclose(G @ x + H @ u, x + 0.01 * (A @ x + B @ u), atol=1e-15)


@pytest.mark.parametrize("n", [0, 1, 2, 5, 16, 31])
def test_matrix_powers(n):
    G = np.random.default_rng(n).normal(size=(3, 3)) * 0.7
    pw = matrix_powers(G, n)
    assert pw.shape == (n + 1, 3, 3)
    for k in range(n + 1):
        ref = np.linalg.matrix_power(G, k)
        assert np.allclose(pw[k], ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(("n_p", "n_c"), [(30, 2), (1, 1), (7, 7), (12, 1), (100, 10)])
def test_nilpotent_cost_equals_the_rollout_cost(n_p, n_c):
    """NilpotentCost's Hessian and gradient terms of Eq. 14 from step-by-step rollouts:
    the prediction is affine in delta, e(delta) = e0 + M delta, with columns of M and
    e0 from rollouts, so H~^T Q~ H~ = M^T Q M and H~^T Q~ e0 = M^T Q e0."""
    rng = np.random.default_rng(n_p + 7 * n_c)
    q_w = np.array([10.0, 20.0, 5.0])
    cost = NilpotentCost(n_p, n_c, q_w)
    qd = np.tile(q_w, n_p)
    for _ in range(3):
        z_r, u_r = rng.normal(size=3), rng.normal(size=3)
        G, H = discretise(*error_model(z_r, u_r, rng.uniform(), rng.uniform(0.5, 2)), 0.01)
        xi, ups = rng.normal(size=3), rng.normal(size=3)
        e0 = rollout(G, H, xi, ups, np.zeros(3 * n_c), n_p)
        M = np.stack(
            [rollout(G, H, np.zeros(3), np.zeros(3), d, n_p) for d in np.eye(3 * n_c)], axis=1
        )
        hqh, hqe = cost.terms(G, H, xi, ups)
        ref_hqh, ref_hqe = M.T @ (qd[:, None] * M), M.T @ (qd * e0)
        assert np.max(np.abs(hqh - ref_hqh)) <= 1e-10 * np.max(np.abs(ref_hqh))
        assert np.max(np.abs(hqe - ref_hqe)) <= 1e-10 * max(1.0, np.max(np.abs(ref_hqe)))


def test_nilpotent_cost_declines_a_general_model():
    G = np.eye(3) + 0.1 * np.random.default_rng(0).normal(size=(3, 3))
    assert NilpotentCost(10, 2, [1.0, 1.0, 1.0]).terms(G, np.eye(3), np.ones(3), np.ones(3)) is None
