"""The limb functions on the configurations still ahead in a stride period."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.gait import TripodGait
from controllers.geometry import TRIPOD_A, TRIPOD_B, RobotGeometry
from controllers.limb import PeriodLimbKernel, PeriodState, limb_constraints

GEOM = RobotGeometry.from_params()
A, B = list(TRIPOD_A), list(TRIPOD_B)


def rot(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


def body_ahead(b, g_now, u, g):
    """Eq. 3 for a constant stride written out: straight line from b at g_now."""
    s_l, psi, s_z = u
    phi = psi + b[2] - g_now * s_z
    d = g - g_now
    return np.array(
        [b[0] + d * s_l * math.cos(phi), b[1] + d * s_l * math.sin(phi), b[2] + d * s_z]
    )


def seen_from(pose, foot):
    """Foot-to-hip stretch and yaw of every leg, foot (6, 2) seen from the body at pose."""
    rel = (rot(pose[2]).T @ (foot - pose[:2]).T).T - GEOM.hip_in_body[:, :2]
    ls = np.hypot(rel[:, 0], rel[:, 1])
    q1 = np.arctan2(rel[:, 1], rel[:, 0]) - GEOM.alpha
    return ls, (q1 + np.pi) % (2 * np.pi) - np.pi


def brute(state, u):
    """The rows as the class docstring defines them, built from poses and points."""
    p0 = GEOM.nominal_foot_in_body[:, :2]
    end = body_ahead(state.body, state.gamma, u, 1.0)
    end_feet = end[:2] + (rot(end[2]) @ p0.T).T
    ls, q1 = np.zeros(6), np.zeros(6)
    if state.first_half or not state.a_landed:
        at = body_ahead(state.body, state.gamma, u, max(state.gamma, 0.5))
        la, qa = seen_from(at, end_feet)
    else:
        la, qa = seen_from(end, state.footholds)
    ls[A], q1[A] = la[A], qa[A]
    if state.first_half:
        lb, qb = seen_from(body_ahead(state.body, state.gamma, u, 0.5), state.footholds)
    else:
        lb, qb = seen_from(np.zeros(3), p0)  # nominal under the end body
    ls[B], q1[B] = lb[B], qb[B]
    return np.concatenate([ls, q1])


strides = st.tuples(st.floats(0.0, 0.3), st.floats(-math.pi, math.pi), st.floats(-0.6, 0.6))


def random_state(seed):
    rng = np.random.default_rng(seed)
    g = float(rng.uniform(0, 1))
    first = g < 0.5
    return PeriodState(
        gamma=g,
        body=rng.normal(0, [0.05, 0.05, 0.1]),
        footholds=GEOM.nominal_foot_in_body[:, :2] + rng.normal(0, 0.02, (6, 2)),
        first_half=first,
        a_landed=(not first) and bool(rng.integers(0, 2)),
    )


@settings(max_examples=60, deadline=None)
@given(strides)
def test_period_start_is_the_papers_semi_period_constraint(u):
    k = PeriodLimbKernel(GEOM, PeriodState.period_start(GEOM))
    g = k.values(np.array(u))
    ref = limb_constraints(np.array(u), GEOM, jacobian=False)
    assert np.allclose(g, ref, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(strides, st.integers(0, 2**31 - 1))
def test_rows_match_a_construction_from_poses_and_points(u, seed):
    state = random_state(seed)
    k = PeriodLimbKernel(GEOM, state)
    g = k.values(np.array(u))
    ref = brute(state, u)
    dq = (g[6:] - ref[6:] + np.pi) % (2 * np.pi) - np.pi
    assert np.allclose(g[:6], ref[:6], atol=1e-12) and np.allclose(dq, 0.0, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(strides, st.integers(0, 2**31 - 1))
def test_jacobian_matches_finite_differences(u, seed):
    k = PeriodLimbKernel(GEOM, random_state(seed))
    u = np.array(u)
    _, jac = k.with_jacobian(u)
    h = 1e-6
    fd = np.zeros((12, 3))
    for c in range(3):
        e = np.zeros(3)
        e[c] = h
        d = k.values(u + e) - k.values(u - e)
        d[6:] = (d[6:] + np.pi) % (2 * np.pi) - np.pi
        fd[:, c] = d / (2 * h)
    assert np.allclose(jac, fd, atol=1e-6)


def test_gait_state_rows_are_the_stretch_the_ik_will_see():
    """The kernel's rows for the stride kept constant equal the IK's configuration then.

    After stride changes in the first half, keep u2 to the end of the period: tripod A
    stands on its latched footholds and, just before T, its stretch from the IK's joint
    angles equals the kernel's row evaluated at T/2 for u2.
    """
    from welch_sim.monitor import horizontal_stretch

    gait = TripodGait(GEOM)
    gait.start_period(0.0, 1.0, (0.3, -0.2, 0.4))
    u1, u2 = np.array([0.2, 0.3, 0.1]), np.array([0.22, 0.5, 0.05])
    for k in range(50):  # stride changes during the first half
        gait.step(k * 0.01, u1 if k < 20 else u2)
    state = gait.limb_state(0.5)
    assert state.a_landed and not state.first_half
    rows = PeriodLimbKernel(GEOM, state).values(u2)
    for k in range(50, 101):
        cmd = gait.step(min(k * 0.01, 1.0 - 1e-9), u2)
    stretch = horizontal_stretch(cmd.q, GEOM)
    assert np.allclose(stretch[A], rows[A], atol=1e-6)
    yaw = cmd.q[:, 0]
    assert np.allclose(yaw[A], rows[6:][A], atol=1e-6)


def test_kernels_of_each_event_state_in_turn_match_the_construction():
    """The constants of which legs have lifted and landed are cached per such state:
    kernels of the three tripod states, built in turn and revisited, each give the rows
    built from poses and points (a cache that mixed the states up would fail here)."""
    rng = np.random.default_rng(7)
    u = np.array([0.15, 0.4, 0.2])
    order = [(True, False), (False, False), (False, True)] * 2 + [(False, False), (True, False)]
    for first, landed in order:
        state = PeriodState(
            gamma=0.3 if first else 0.7,
            body=rng.normal(0, [0.05, 0.05, 0.1]),
            footholds=GEOM.nominal_foot_in_body[:, :2] + rng.normal(0, 0.02, (6, 2)),
            first_half=first,
            a_landed=landed,
        )
        g = PeriodLimbKernel(GEOM, state).values(u)
        ref = brute(state, u)
        dq = (g[6:] - ref[6:] + np.pi) % (2 * np.pi) - np.pi
        assert np.allclose(g[:6], ref[:6], atol=1e-12) and np.allclose(dq, 0.0, atol=1e-12)
