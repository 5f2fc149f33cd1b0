"""Limb stretch and yaw at the semi-period (Eq. 6-11) against homogeneous transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controllers.feasible import FeasibleRegion
from controllers.geometry import TRIPOD_A, RobotGeometry
from controllers.limb import LimbBounds, limb_constraints, semi_period_feet, stretch_yaw

GEOM = RobotGeometry.from_params()


def trans(x, y):
    m = np.eye(4)
    m[0, 3], m[1, 3] = x, y
    return m


def rot_z(a):
    c, s = math.cos(a), math.sin(a)
    m = np.eye(4)
    m[:2, :2] = [[c, -s], [s, c]]
    return m


def brute_force(u, geom=GEOM, swing=TRIPOD_A):
    """Eq. 6 (stance) and Eq. 7 (swing legs: ``swing``) with Trans . Rot, then Eq. 9-11."""
    s_l, psi, s_z = u
    t_ms = np.linalg.inv(trans(s_l / 2 * math.cos(psi), s_l / 2 * math.sin(psi)) @ rot_z(s_z / 2))
    t_se = trans(s_l * math.cos(psi), s_l * math.sin(psi)) @ rot_z(s_z)
    ls, q1, feet = [], [], []
    for j in range(6):
        a = math.pi / 3 * j + geom.leg1_azimuth
        p0 = np.array(
            [
                (geom.body_radius + geom.l1 + geom.l2) * math.cos(a),
                (geom.body_radius + geom.l1 + geom.l2) * math.sin(a),
                -geom.height,
                1.0,
            ]
        )
        p = t_ms @ t_se @ p0 if j in swing else t_ms @ p0
        hip = geom.body_radius * np.array([math.cos(a), math.sin(a)])
        d = p[:2] - hip
        feet.append(p[:2])
        ls.append(math.hypot(*d))
        q1.append(math.remainder(math.atan2(d[1], d[0]) - a, 2 * math.pi))
    return np.array(ls), np.array(q1), np.array(feet)


strides = st.tuples(st.floats(0.0, 0.4), st.floats(-math.pi, math.pi), st.floats(-1.4, 1.4))


@settings(max_examples=150, deadline=None)
@given(u=strides)
def test_stretch_and_yaw_match_homogeneous_transforms(u):
    ls_bf, q1_bf, feet_bf = brute_force(u)
    ls, q1 = stretch_yaw(np.array(u), GEOM)
    np.testing.assert_allclose(semi_period_feet(np.array(u), GEOM), feet_bf, atol=1e-12)
    np.testing.assert_allclose(ls, ls_bf, atol=1e-12)
    np.testing.assert_allclose(np.cos(q1), np.cos(q1_bf), atol=1e-12)
    np.testing.assert_allclose(np.sin(q1), np.sin(q1_bf), atol=1e-12)


@settings(max_examples=150, deadline=None)
@given(u=strides)
def test_analytic_jacobians_match_finite_differences(u):
    u = np.array(u)
    g, dg = limb_constraints(u, GEOM, jacobian=True)
    assert dg.shape == (12, 3)
    h = 1e-6
    fd = np.zeros((12, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        gp = limb_constraints(u + e, GEOM, jacobian=False)
        gm = limb_constraints(u - e, GEOM, jacobian=False)
        diff = gp - gm
        diff[6:] = np.remainder(diff[6:] + math.pi, 2 * math.pi) - math.pi  # yaw wrap
        fd[:, k] = diff / (2 * h)
    assume(np.all(g[:6] > 0.05))  # away from the hip, where atan2 is smooth
    assume(np.all(np.abs(g[6:]) < 3.0))  # away from the yaw wrap
    np.testing.assert_allclose(dg, fd, rtol=1e-6, atol=1e-7)


def test_jacobians_are_vectorised():
    rng = np.random.default_rng(0)
    u = rng.uniform([0, -3, -1], [0.3, 3, 1], size=(5, 4, 3))
    ls, q1, dls, dq1 = stretch_yaw(u, GEOM, jacobian=True)
    assert ls.shape == q1.shape == (5, 4, 6) and dls.shape == dq1.shape == (5, 4, 6, 3)
    one = stretch_yaw(u[3, 1], GEOM, jacobian=True)
    for a, b in zip((ls, q1, dls, dq1), one, strict=True):
        np.testing.assert_allclose(a[3, 1], b)


def test_nominal_stride_gives_the_nominal_stretch_and_zero_yaw():
    ls, q1 = stretch_yaw(np.zeros(3), GEOM)
    np.testing.assert_allclose(ls, GEOM.l1 + GEOM.l2, atol=1e-15)
    np.testing.assert_allclose(q1, 0.0, atol=1e-15)
    # the nominal foot-to-hip distance, from the geometry itself
    d = GEOM.nominal_foot_in_body[:, :2] - GEOM.hip_in_body[:, :2]
    np.testing.assert_allclose(ls, np.hypot(d[:, 0], d[:, 1]), atol=1e-15)


def test_limb_bounds_are_eq_10_11():
    b = LimbBounds.from_geometry(GEOM)
    np.testing.assert_allclose(b.lower[:6], 0.0)
    np.testing.assert_allclose(b.upper[:6], GEOM.s_hor_max)
    np.testing.assert_allclose(b.lower[6:], -math.pi / 3)
    np.testing.assert_allclose(b.upper[6:], math.pi / 3)
    m = LimbBounds.from_geometry(GEOM, stretch_max=0.3, yaw_margin=0.1)
    np.testing.assert_allclose(m.lower[:6], 0.0)
    np.testing.assert_allclose(m.upper[:6], 0.3)
    np.testing.assert_allclose(m.lower[6:], -math.pi / 3 + 0.1)
    np.testing.assert_allclose(m.upper[6:], math.pi / 3 - 0.1)


@pytest.mark.parametrize(
    "swing",
    [(), tuple(range(6)), tuple(j for j in range(6) if j not in TRIPOD_A)],
    ids=["all-stance", "all-swing", "tripods-swapped"],
)
def test_limb_constraints_take_the_roles_given(swing):
    """``lam`` reaches the constraint values and Jacobians (with and without Jacobian)."""
    lam = np.array([1.0 if j in swing else -1.0 for j in range(6)])
    u = np.array([0.2, 0.4, 0.3])
    ls_bf, q1_bf, _ = brute_force(u, swing=swing)
    g = limb_constraints(u, GEOM, jacobian=False, lam=lam)
    np.testing.assert_allclose(g, np.concatenate([ls_bf, q1_bf]), atol=1e-12)
    g_j, dg = limb_constraints(u, GEOM, jacobian=True, lam=lam)
    np.testing.assert_allclose(g_j, np.concatenate([ls_bf, q1_bf]), atol=1e-12)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        fd = (
            np.concatenate(brute_force(u + e, swing=swing)[:2])
            - np.concatenate(brute_force(u - e, swing=swing)[:2])
        ) / (2 * h)
        np.testing.assert_allclose(dg[:, k], fd, rtol=1e-6, atol=1e-7)


def test_stance_feet_stay_feasible_at_every_instant():
    """The semi-period is the worst instant for the standing feet (Sec. 3.1's claim).

    Tripod B stands through the first half at its start foothold, tripod A through the
    second half at its end foothold; the body moves by Eq. 1 with a linear Gamma_B.
    """
    region = FeasibleRegion.compute(GEOM)
    rng = np.random.default_rng(7)
    p0 = GEOM.nominal_foot_in_body[:, :2]
    hip = GEOM.hip_in_body[:, :2]
    gam = np.linspace(0.0, 1.0, 41)
    for _ in range(200):
        psi, s_z = rng.uniform(-math.pi, math.pi), rng.uniform(*region.sz_range)
        s_l = float(region.s_l_max(psi, s_z, exact=True)) * rng.uniform(0.9, 1.0)
        e = np.array([math.cos(psi), math.sin(psi)])
        for g in gam:
            c, s = math.cos(g * s_z), math.sin(g * s_z)
            r_t = np.array([[c, s], [-s, c]])  # Rot(-g S_z)
            for j in range(6):
                if j in TRIPOD_A and g >= 0.5:
                    cz, sz = math.cos(s_z), math.sin(s_z)
                    world = np.array([[cz, -sz], [sz, cz]]) @ p0[j] + s_l * e
                elif j not in TRIPOD_A and g <= 0.5:
                    world = p0[j]
                else:
                    continue
                d = r_t @ (world - g * s_l * e) - hip[j]
                assert math.hypot(*d) <= GEOM.s_hor_max + 1e-9
                yaw = math.remainder(math.atan2(d[1], d[0]) - GEOM.alpha[j], 2 * math.pi)
                assert abs(yaw) <= math.pi / 3 + 1e-9


@pytest.mark.parametrize("lam", [np.ones(6), -np.ones(6)])
def test_explicit_roles(lam):
    u = np.array([0.2, 0.4, 0.3])
    ls, _ = stretch_yaw(u, GEOM, lam=lam)
    ls_default, _ = stretch_yaw(u, GEOM)
    role = GEOM.tripod_sign == lam
    np.testing.assert_allclose(ls[role], ls_default[role])
    assert not np.allclose(ls[~role], ls_default[~role])


def test_single_precision_strides_are_evaluated_in_double_precision():
    """float32 strides give the feet, stretch, yaw and Jacobians of their float64 values."""
    rng = np.random.default_rng(5)
    u = rng.uniform([0, -3, -1], [0.3, 3, 1], size=(6, 3)).astype(np.float32)
    u64 = u.astype(np.float64)
    got = (semi_period_feet(u, GEOM), *stretch_yaw(u, GEOM, jacobian=True))
    ref = (semi_period_feet(u64, GEOM), *stretch_yaw(u64, GEOM, jacobian=True))
    for a, b in zip(got, ref, strict=True):
        assert a.dtype == np.float64
        np.testing.assert_array_equal(a, b)
