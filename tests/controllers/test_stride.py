"""Body-level stride kinematics (Eq. 1-4)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from controllers.frames import compose
from controllers.stride import error_model, gamma_b, nominal_model, pose_in_period


def eq2_world_pose(start, u, gamma):
    """Eq. 1 then Eq. 2, written out."""
    s_l, psi, s_z = u
    x_b, y_b, th_b = gamma * s_l * math.cos(psi), gamma * s_l * math.sin(psi), gamma * s_z
    X0, Y0, T0 = start
    return np.array(
        [
            x_b * math.cos(T0) - y_b * math.sin(T0) + X0,
            x_b * math.sin(T0) + y_b * math.cos(T0) + Y0,
            th_b + T0,
        ]
    )


def test_a_b_equal_finite_difference_jacobians():
    rng = np.random.default_rng(0)
    h = 1e-6
    for _ in range(200):
        z = rng.uniform([-3, -3, -4], [3, 3, 4])
        u = rng.uniform([0.0, -math.pi, -1.3], [0.35, math.pi, 1.3])
        g, gd = rng.uniform(0, 1), rng.uniform(0.1, 3.0)
        A, B = error_model(z, u, g, gd)
        A_fd, B_fd = np.zeros((3, 3)), np.zeros((3, 3))
        for k in range(3):
            e = np.zeros(3)
            e[k] = h
            A_fd[:, k] = (nominal_model(z + e, u, g, gd) - nominal_model(z - e, u, g, gd)) / (2 * h)
            B_fd[:, k] = (nominal_model(z, u + e, g, gd) - nominal_model(z, u - e, g, gd)) / (2 * h)
        for M, M_fd in ((A, A_fd), (B, B_fd)):
            scale = max(1.0, float(np.max(np.abs(M_fd))))
            assert np.max(np.abs(M - M_fd)) <= 1e-6 * scale


def test_error_model_is_vectorised():
    rng = np.random.default_rng(1)
    z, u = rng.normal(size=(4, 5, 3)), rng.normal(size=(4, 5, 3))
    g, gd = rng.uniform(size=(4, 5)), rng.uniform(size=(4, 5))
    A, B = error_model(z, u, g, gd)
    assert A.shape == B.shape == (4, 5, 3, 3)
    A1, B1 = error_model(z[2, 3], u[2, 3], float(g[2, 3]), float(gd[2, 3]))  # scalar path
    np.testing.assert_allclose(A[2, 3], A1, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(B[2, 3], B1, rtol=1e-14, atol=1e-15)
    F = nominal_model(z, u, g, gd)
    assert F.shape == (4, 5, 3)
    F1 = nominal_model(z[2, 3], u[2, 3], float(g[2, 3]), float(gd[2, 3]))  # scalar path
    np.testing.assert_allclose(F[2, 3], F1, rtol=1e-14, atol=1e-15)
    # and against Eq. 3 written out
    zz, uu, gg, gg_d = z[1, 4], u[1, 4], float(g[1, 4]), float(gd[1, 4])
    a = zz[2] - gg * uu[2] + uu[1]
    eq3 = [gg_d * uu[0] * math.cos(a), gg_d * uu[0] * math.sin(a), gg_d * uu[2]]
    np.testing.assert_allclose(nominal_model(zz, uu, gg, gg_d), eq3, rtol=1e-14, atol=1e-15)


def test_gamma_b_ends_and_rate():
    T = 0.8
    g, gd = gamma_b(np.array([0.0, T]), T)
    np.testing.assert_allclose(g, [0.0, 1.0])
    tau = np.linspace(0.01, T - 0.01, 50)
    h = 1e-7
    fd = (gamma_b(tau + h, T)[0] - gamma_b(tau - h, T)[0]) / (2 * h)
    np.testing.assert_allclose(gamma_b(tau, T)[1], fd, rtol=1e-6)
    g_out, gd_out = gamma_b(np.array([-0.1, T + 0.1]), T)
    np.testing.assert_allclose(g_out, [0.0, 1.0])
    np.testing.assert_allclose(gd_out, [0.0, 0.0])


@settings(max_examples=40, deadline=None)
@given(
    start=st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-2 * math.pi, 2 * math.pi)),
    u=st.tuples(st.floats(0, 0.35), st.floats(-math.pi, math.pi), st.floats(-1.3, 1.3)),
    period=st.floats(0.3, 2.0),
)
def test_integrating_eq3_lands_on_eq2(start, u, period):
    start, u = np.array(start), np.array(u)

    def rhs(t, z):
        g, gd = gamma_b(t, period)
        return nominal_model(z, u, g, gd)

    sol = solve_ivp(rhs, (0.0, period), start, rtol=1e-11, atol=1e-12, dense_output=True)
    np.testing.assert_allclose(sol.y[:, -1], eq2_world_pose(start, u, 1.0), atol=1e-8)
    mid = 0.37 * period
    np.testing.assert_allclose(sol.sol(mid), eq2_world_pose(start, u, 0.37), atol=1e-8)
    # and the module's Eq. 1-2 agree with the written-out form
    np.testing.assert_allclose(
        compose(start, pose_in_period(u, 0.37)), eq2_world_pose(start, u, 0.37), atol=1e-12
    )
