"""Tripod gait on a measured surface: swing feet land on it, stance feet keep the plan."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.gait import GaitConfig, GaitError, TripodGait
from controllers.geometry import TRIPOD_A, TRIPOD_B, RobotGeometry

GEOM = RobotGeometry.from_params()
H = GEOM.height
A, B = list(TRIPOD_A), list(TRIPOD_B)
T = 0.8  # [s] stride period
U = np.array([0.12, 0.4, 0.1])  # stride (S_l, Psi, S_z), inside the limb constraints
START = np.array([0.3, -0.2, 0.5])


def tilted_surface(roll=0.03, pitch=-0.02, height=H - 0.004):
    """A plane seen from a body rolled and pitched over it, the body ``height`` above."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rot = rx @ ry  # body in surface coordinates
    return rot.T @ np.array([0.0, 0.0, 1.0]), height


def run(times, config=None, surface=None):
    gait = TripodGait(GEOM, config)
    gait.start_period(0.0, T, START)
    return [gait.step(t, U, surface_in_body=surface) for t in times]


def plane_residual(feet, surface):
    n, h = surface
    return feet @ n + h


def test_nominal_surface_changes_nothing():
    times = np.linspace(0.0, T - 1e-3, 37)
    plain = run(times)
    nominal = run(times, surface=(np.array([0.0, 0.0, 1.0]), H))
    for c0, c1 in zip(plain, nominal, strict=True):
        np.testing.assert_allclose(c1.q, c0.q, atol=1e-12)


@pytest.mark.parametrize("press", [0.0, 0.003])
def test_swing_feet_land_on_the_measured_surface(press):
    surface = tilted_surface()
    (cmd,) = run([0.5 * T - 1e-7], GaitConfig(press_depth=press), surface)
    feet = GEOM.foot_in_body(cmd.q)
    n = surface[0]
    # Landing tripod A: on the measured plane, pressed ``press`` into it along body z.
    np.testing.assert_allclose(plane_residual(feet[A], surface), -press * n[2], atol=1e-6)
    # Standing tripod B: on the nominal surface of the plan (minus the press).
    np.testing.assert_allclose(feet[B, 2], -H - press, atol=1e-9)


def test_all_legs_mode_puts_stance_feet_on_the_surface():
    surface = tilted_surface(roll=-0.04, pitch=0.01, height=H + 0.003)
    (cmd,) = run([0.2 * T], GaitConfig(surface_legs="all"), surface)
    feet = GEOM.foot_in_body(cmd.q)
    np.testing.assert_allclose(plane_residual(feet[B], surface), 0.0, atol=1e-9)


@pytest.mark.parametrize("s", [0.0, 0.1, 0.37, 0.5, 0.8])
def test_swing_blend_follows_the_horizontal_profile(s):
    """The normal shift of a swing foot is Gamma_F(s) of its full value at touch-down."""
    surface = tilted_surface()
    n, h = surface
    t = s * 0.5 * T + 0.5 * T  # tripod B's swing in the second half
    (c0,) = run([t])
    (c1,) = run([t], surface=surface)
    f0, f1 = GEOM.foot_in_body(c0.q), GEOM.foot_in_body(c1.q)
    np.testing.assert_allclose(f1[:, :2], f0[:, :2], atol=1e-9)  # horizontal = the plan
    gamma_f = s - math.sin(2 * math.pi * s) / (2 * math.pi)
    z_surface = -(h + n[0] * f0[B, 0] + n[1] * f0[B, 1]) / n[2]
    np.testing.assert_allclose(f1[B, 2] - f0[B, 2], gamma_f * (z_surface + H), atol=1e-9)
    np.testing.assert_allclose(f1[A, 2], f0[A, 2], atol=1e-12)  # stance A as planned


def test_only_the_touch_down_steps_the_targets():
    """Swing targets are continuous; the landed foot steps by its shift at T/2 only."""
    surface = tilted_surface()
    n, h = surface
    dt = 2e-3
    times = np.arange(0.0, T - 1e-9, dt)
    feet = np.array([GEOM.foot_in_body(c.q) for c in run(times, surface=surface)])
    feet0 = np.array([GEOM.foot_in_body(c.q) for c in run(times)])
    dz = np.abs(np.diff(feet[:, :, 2] - feet0[:, :, 2], axis=0))  # (steps, legs)
    i_td = int(np.searchsorted(times, 0.5 * T)) - 1  # step across the touch-down of A
    shift_a = -(h + n[0] * feet0[i_td, A, 0] + n[1] * feet0[i_td, A, 1]) / n[2] + H
    np.testing.assert_allclose(dz[i_td, A], np.abs(shift_a), atol=1e-3)
    others = np.delete(dz, i_td, axis=0)
    assert others.max() < 1e-3, others.max()


@pytest.mark.parametrize(
    "surface",
    [
        (np.array([0.0, 1.0, 0.0]), H),  # normal in the body plane
        (np.array([0.0, 0.0, 1.0]), math.nan),
        (np.array([math.inf, 0.0, 1.0]), H),
    ],
)
def test_bad_surface_raises(surface):
    with pytest.raises(GaitError, match="surface_in_body"):
        run([0.1], surface=surface)


def test_bad_config_raises():
    with pytest.raises(GaitError, match="surface_legs"):
        GaitConfig(surface_legs="stance")
    with pytest.raises(GaitError, match="press_depth"):
        GaitConfig(press_depth=-0.001)


@pytest.mark.parametrize("tripod, t_land", [(A, 0.5 * T), (B, 0.0)])
def test_a_landed_foot_stays_on_the_measured_surface_for_the_landing_hold(tripod, t_land):
    """Up to ``landing_hold`` after touch-down the landed feet stay on the measured plane,
    at 1.5 holds they are half way back to the nominal surface, from 2 holds on there
    (tripod A lands at T/2; tripod B landed at the period start, the end of the last)."""
    surface = tilted_surface()
    hold = 0.1
    times = t_land + np.array([0.02, 0.09, 0.15, 0.21, 0.3])
    cmds = run(times, GaitConfig(landing_hold=hold), surface)
    plain = run(times, GaitConfig(), surface)  # no hold: the step at touch-down
    n, h = surface
    for t, cmd, step in zip(times, cmds, plain, strict=True):
        feet = GEOM.foot_in_body(cmd.q)[tripod]
        z_m = -(h + n[0] * feet[:, 0] + n[1] * feet[:, 1]) / n[2]  # the plane under them
        since = t - t_land
        w = 1.0 if since <= hold else max(0.0, 2.0 - since / hold)
        np.testing.assert_allclose(feet[:, 2], -H + w * (z_m + H), atol=1e-6)
        np.testing.assert_allclose(GEOM.foot_in_body(step.q)[tripod, 2], -H, atol=1e-9)
    assert np.abs(z_m + H).min() > 1e-3  # the plane is millimetres off the nominal surface


def test_a_bad_landing_hold_is_refused():
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(GaitError, match="landing_hold"):
            GaitConfig(landing_hold=bad)
