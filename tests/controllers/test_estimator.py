"""Leg odometry: poses recovered from joint angles made by IK of known footholds."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.estimator import (
    HeadingFilter,
    LegOdometry,
    gravity_heading,
    rigid_fit_2d,
    stance_normal,
    zero_rate_bias,
)
from controllers.frames import compose, express
from controllers.geometry import RobotGeometry
from controllers.ik import leg_ik

GEOM = RobotGeometry.from_params()


def test_rigid_fit_recovers_a_known_transform():
    rng = np.random.default_rng(1)
    src = rng.uniform(-0.4, 0.4, (4, 2))
    th, d = 0.3, np.array([0.05, -0.02])
    r = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    dst = src @ r.T + d
    d_fit, th_fit = rigid_fit_2d(src, dst)
    np.testing.assert_allclose(d_fit, d, atol=1e-12)
    assert abs(th_fit - th) < 1e-12


def _joints(body, footholds):
    feet = np.zeros((6, 3))
    feet[:, :2] = express(body, footholds)
    feet[:, 2] = -GEOM.height
    return leg_ik(feet, GEOM).q.reshape(24)


def test_odometry_follows_a_body_over_fixed_stance_feet():
    start = np.array([0.2, -0.1, 0.3])
    footholds = compose(start, np.c_[GEOM.nominal_foot_in_body[:, :2], np.zeros(6)])[:, :2]
    odo = LegOdometry(GEOM, start, gyro_weight=0.0)
    stance = np.ones(6, dtype=bool)
    body = start.copy()
    odo.update(_joints(body, footholds), stance, 0.0, 0.01)
    for _ in range(20):  # 2 cm forward-left and 0.01 rad per tick, feet fixed
        body = compose(body, np.array([0.002, 0.001, 0.01]))
        est = odo.update(_joints(body, footholds), stance, 0.0, 0.01)
    np.testing.assert_allclose(est, body, atol=1e-9)


def test_the_gyro_share_carries_its_bias_into_the_heading():
    start = np.zeros(3)
    footholds = GEOM.nominal_foot_in_body[:, :2].copy()
    stance = np.ones(6, dtype=bool)
    odo = LegOdometry(GEOM, start, gyro_weight=0.5)
    q = _joints(start, footholds)
    for _ in range(101):  # standing still, the gyro reads a bias of 0.01 rad/s
        est = odo.update(q, stance, 0.01, 0.01)
    assert abs(est[2] - 0.5 * 0.01 * 1.0) < 1e-9


def _rot(axis: str, a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    if axis == "y":
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_gravity_heading_recovers_a_known_heading_on_a_wall_and_an_incline():
    # A support plane whose normal is tilted from vertical by `incl` about the plane's
    # x axis: its coordinates in the world are R_ws = Rx(incl). Gravity (0, 0, -g) in the
    # plane's coordinates is R_ws^T g; a body at heading theta about the plane's normal
    # has R_sb = Rz(theta), and at rest the accelerometer reads R_sb^T R_ws^T (-g).
    g = np.array([0.0, 0.0, -9.81])
    for incl in (np.pi / 2, 0.6, 0.2):
        up_s = -(_rot("x", incl).T @ g)
        for theta in (-2.9, -0.4, 0.0, 1.1, 3.0):
            f_body = _rot("z", theta).T @ up_s
            th, s = gravity_heading(f_body, up_s[:2])
            assert abs(np.angle(np.exp(1j * (th - theta)))) < 1e-12
            assert s == pytest.approx(np.sin(incl), abs=1e-12)
            # A body tilted against the plane (R_sb = Rz Rx Ry): with the support's normal
            # in body coordinates the heading (its x axis projected) is exact; taking the
            # body's own plane instead errs by the tilt times cot(inclination).
            r_sb = _rot("z", theta) @ _rot("x", 0.03) @ _rot("y", -0.02)
            tilted = r_sb.T @ up_s
            th_n, _ = gravity_heading(tilted, up_s[:2], normal=r_sb.T @ np.array([0, 0, 1.0]))
            heading = np.arctan2(r_sb[1, 0], r_sb[0, 0])
            assert abs(np.angle(np.exp(1j * (th_n - heading)))) < 1e-12
            th_b, _ = gravity_heading(tilted, up_s[:2])
            err = abs(np.angle(np.exp(1j * (th_b - heading))))
            assert err < 0.03 / np.tan(incl) + 1e-3
            if incl < 1.0:
                assert err > 1e-3  # the normal matters on an incline
    # On the floor the in-plane part is zero: no conditioning, nothing to say.
    feet = np.c_[GEOM.nominal_foot_in_body[:, :2], np.full(6, -GEOM.height)] @ r_sb
    np.testing.assert_allclose(stance_normal(feet, [1, 0, 1, 0, 1, 0]), r_sb.T[:, 2], atol=1e-12)
    assert stance_normal(feet, [1, 1, 0, 0, 0, 0]) is None
    _, s_floor = gravity_heading(np.array([0.0, 0.0, 9.81]), np.zeros(2))
    assert s_floor == 0.0


def test_zero_rate_update_estimates_a_known_bias():
    rng = np.random.default_rng(5)
    bias, sigma, n = 0.002, 0.0017, 500
    rates = bias + sigma * rng.standard_normal(n)
    est, var = zero_rate_bias(rates)
    # The mean of n white readings: within 4 standard errors sigma / sqrt(n) of the bias,
    # and the reported variance is that standard error's square.
    assert abs(est - bias) < 4.0 * sigma / np.sqrt(n)
    assert var == pytest.approx(sigma**2 / n, rel=0.2)
    with pytest.raises(ValueError):
        zero_rate_bias([0.1])


def test_the_heading_filter_removes_the_bias_it_was_given_and_learns_it_from_gravity():
    # Standing still, the gyro reads a bias of 0.01 rad/s (as in the plain blend's test,
    # which drifts by 0.5 * 0.01 rad/s): a zero-rate estimate of it cancels the drift.
    start = np.zeros(3)
    footholds = GEOM.nominal_foot_in_body[:, :2].copy()
    stance = np.ones(6, dtype=bool)
    q = _joints(start, footholds)
    filt = HeadingFilter(0.0, 0.01, 1e-12, 1e-10, 0.0)
    odo = LegOdometry(GEOM, start, gyro_weight=0.5, heading_filter=filt)
    for _ in range(101):
        est = odo.update(q, stance, 0.01, 0.01)
    assert abs(est[2]) < 1e-12
    # Without an estimate (bias 0, uncertain), heading measurements of the true 0 both
    # hold the heading and make the bias observable: the filter converges on 0.01 rad/s.
    filt = HeadingFilter(0.0, 0.0, 0.01**2, 1e-8, 1e-12)
    odo = LegOdometry(GEOM, start, gyro_weight=0.5, heading_filter=filt)
    for _ in range(3000):
        est = odo.update(q, stance, 0.01, 0.01, heading=(0.0, 1e-4))
    assert abs(filt.bias - 0.01) < 0.1 * 0.01
    assert abs(est[2]) < 0.5 * 0.01 * 1.0 * 0.1  # a tenth of the 1 s drift without it
