"""The quasi-static load model of controllers/loads_model.py: equilibrium, the
configurations against the limb functions, the Jacobian against finite differences."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from controllers.gait_pattern import TRIPOD, preset
from controllers.geometry import TRIPOD_A, RobotGeometry
from controllers.ik import leg_ik
from controllers.limb import semi_period_feet
from controllers.loads_model import (
    LoadBounds,
    LoadKernel,
    LoadModel,
    event_feet,
    load_cases,
    stance_loads,
)
from controllers.params import load_params
from controllers.statics import LegMasses, servo_torques

GEOM = RobotGeometry.from_params(load_params())
LEGS = LegMasses(
    mass=(0.2, 0.25, 0.2, 0.1, 0.05),
    com=((0.045, 0, 0), (0.075, 0, 0), (0, 0, -0.08), (0, 0, -0.07), (0, 0, 0.008)),
)


def _model(gravity=(0.0, -9.81, 0.0), split="min_norm", body_mass=8.0) -> LoadModel:
    return LoadModel(
        geom=GEOM,
        legs=LEGS,
        body_mass=body_mass,
        body_com=(0.01, -0.02, 0.005),
        gravity=gravity,
        adhesion=150.0,
        friction=0.8,
        torque_limit=(25.0, 25.0, 25.0, 12.0),
        joint_stiffness=(1000.0, 1000.0, 1000.0, 300.0),
        radii=(0.02, 0.02, 0.018, 0.015, 0.035),
        cup_height=0.02,
        split=split,
    )


STANCE_B = np.array([j not in TRIPOD_A for j in range(6)])


@pytest.mark.parametrize("split", ["min_norm", "stiffness"])
def test_cup_forces_balance_the_whole_robot(split):
    """Newton and Euler for the robot as one body: the cup forces and every part's
    gravity (summed here part by part from the frames) add up to no force and no moment."""
    m = _model(split=split)
    u = np.array([0.12, 0.4, 0.2])
    q = leg_ik(event_feet(GEOM, TRIPOD, u, 0.5), GEOM).q
    heading = 0.7
    loads = stance_loads(m, q, heading, STANCE_B)
    c, s = np.cos(heading), np.sin(heading)
    g = np.array([s * -9.81, c * -9.81, 0.0])  # (0, -9.81, 0) of the support in the body
    from controllers.statics import part_centres

    (origins, _, _), x = part_centres(GEOM, LEGS, q)
    force = loads.force.sum(axis=0) + m.total_mass * g
    moment = np.cross(origins[:, 4], loads.force).sum(axis=0) + loads.moment.sum(axis=0)
    moment += np.cross(x, np.asarray(LEGS.mass)[:, None] * g).sum(axis=(0, 1))
    moment += np.cross(np.asarray(m.body_com), m.body_mass * g)
    assert np.abs(force).max() < 1e-9
    assert np.abs(moment).max() < 1e-9
    assert np.all(loads.force[~STANCE_B] == 0.0)
    assert loads.tension == pytest.approx(-loads.force[:, 2])


@pytest.mark.parametrize("clamped", [True, False])
def test_clamped_cups_leave_joint_4_nothing_to_hold(clamped):
    """A clamped cup takes the pitch moment: q4's torque is 0 on the stance legs, and
    the moment is about the leg's pitch axis; a point contact loads q4 with l4 x shear."""
    m = dataclasses.replace(_model(), clamped_cups=clamped)
    u = np.array([0.1, 0.3, 0.1])
    q = leg_ik(event_feet(GEOM, TRIPOD, u, 0.5), GEOM).q
    loads = stance_loads(m, q, 0.2, STANCE_B)
    tau4 = np.abs(loads.torque[STANCE_B, 3])
    if clamped:
        assert tau4.max() < 1e-12
        from controllers.statics import all_leg_frames

        a4 = all_leg_frames(GEOM, q)[2][:, 3]
        assert np.abs(np.cross(loads.moment[STANCE_B], a4[STANCE_B])).max() < 1e-12
        assert np.abs(loads.moment[STANCE_B]).max() > 0.5
    else:
        assert tau4.min() > 0.5
        assert np.all(loads.moment == 0.0)


def test_min_norm_split_on_level_ground_is_the_lever_rule():
    """Three cups on level ground, the centre of mass above the origin: the vertical
    forces are the lever rule of the tripod (equal thirds by symmetry), no shear."""
    m = dataclasses.replace(_model(gravity=(0.0, 0.0, -9.81)), body_com=(0.0, 0.0, 0.0))
    q = leg_ik(GEOM.nominal_foot_in_body, GEOM).q
    loads = stance_loads(m, q, 0.0, STANCE_B)
    w = m.total_mass * 9.81
    assert loads.force[STANCE_B, 2] == pytest.approx(np.full(3, w / 3.0), rel=1e-9)
    assert np.abs(loads.force[:, :2]).max() < 1e-9


def test_torques_are_the_leg_statics_of_the_predicted_cup_forces():
    m = _model()
    q = leg_ik(GEOM.nominal_foot_in_body, GEOM).q
    loads = stance_loads(m, q, 0.3, STANCE_B)
    g = np.array([np.sin(0.3) * -9.81, np.cos(0.3) * -9.81, 0.0])
    wrench = np.concatenate([loads.force, loads.moment], axis=1)
    assert loads.torque == pytest.approx(servo_torques(GEOM, LEGS, q, g, wrench), abs=1e-12)


def test_tripod_event_is_eq8_semi_period():
    """The tripod's only event is the semi-period, with both stance tripods, and its feet
    are Eq. 8's (controllers/limb.py)."""
    cases = load_cases(TRIPOD)
    assert [s for s, _ in cases] == [0.5, 0.5]
    assert {tuple(np.flatnonzero(st)) for _, st in cases} == {(0, 2, 4), (1, 3, 5)}
    rng = np.random.default_rng(1)
    u = rng.uniform([-0.2, -3, -0.5], [0.2, 3, 0.5], size=(20, 3))
    feet = event_feet(GEOM, TRIPOD, u, 0.5)
    assert feet[..., :2] == pytest.approx(semi_period_feet(u, GEOM), abs=1e-12)


@pytest.mark.parametrize("gait", ["tripod", "wave"])
def test_jacobian_matches_central_differences(gait):
    pattern = preset(gait)
    kernel = LoadKernel(_model(), pattern, LoadBounds(), gamma=0.2, heading=0.4)
    rng = np.random.default_rng(7)
    for u in rng.uniform([0.02, -3.0, -0.3], [0.15, 3.0, 0.3], size=(4, 3)):
        g, jac = kernel.with_jacobian(u)
        assert g == pytest.approx(kernel.values(u), abs=1e-12)
        h = 1e-6
        fd = np.stack(
            [(kernel.values(u + h * e) - kernel.values(u - h * e)) / (2 * h) for e in np.eye(3)],
            axis=-1,
        )
        scale = np.maximum(1.0, np.abs(fd))
        assert np.abs(jac - fd).max() / scale.max() < 1e-5
        assert np.abs(jac).max() > 0.1  # the rows do depend on the stride


def test_rows_respond_to_a_payload_and_the_margins():
    """On the wall, more mass: the upper cup pulls harder and the lower presses harder
    (the peel moment), the servos work harder; a larger margin, a lower bound."""
    u = np.array([0.1, np.pi / 2, 0.0])
    light = LoadKernel(_model(body_mass=3.0), TRIPOD).values(u)
    heavy = LoadKernel(_model(body_mass=13.0), TRIPOD).values(u)
    k = 3  # three stance cups per case: the first 3 rows are the tensions of case 1
    assert heavy[:k].max() > light[:k].max() > 0.0
    assert heavy[:k].min() < light[:k].min() < 0.0
    torques = slice(5 * k, 9 * k)
    assert np.abs(heavy[torques]).max() > 1.5 * np.abs(light[torques]).max()
    tight = LoadKernel(_model(), TRIPOD, LoadBounds(min_pull_off_margin=0.5))
    assert np.all(tight.bounds[1][:k] == 0.5)


def _tight_kernel(anchor=None) -> LoadKernel:
    """The wall's loads with a torque bound that a long stride along x crosses."""
    m = _model()
    u_long = np.array([0.15, 0.0, 0.0])
    free = LoadKernel(m, TRIPOD, LoadBounds(max_torque_ratio=1.0))
    rows = np.r_[15:27, 42:54]  # torque ratios of both cases' three stance legs
    r0 = np.abs(free.values(np.zeros(3))[rows]).max()
    r1 = np.abs(free.values(u_long)[rows]).max()
    assert r1 > r0 + 0.02  # the stride does load the servos
    bounds = LoadBounds(max_torque_ratio=0.5 * (r0 + r1))
    return LoadKernel(m, TRIPOD, bounds, anchor=anchor)


def test_mpc_with_load_rows_keeps_them_and_without_does_not():
    from controllers.limb import PeriodLimbKernel, PeriodState
    from controllers.loads_model import StackedKernel, feasible_fraction
    from controllers.mpc import StrideMpc

    limb = PeriodLimbKernel(GEOM, PeriodState.period_start(GEOM))
    u_long = np.array([0.15, 0.0, 0.0])
    # the policy's reference at a period start: shortened to what the loads admit
    alpha = feasible_fraction(_tight_kernel(), u_long)
    assert 0.0 < alpha < 1.0
    u_ref = alpha * u_long
    xi = np.array([-0.3, 0.0, 0.0])  # far behind: the MPC lengthens the stride
    plain = StrideMpc(GEOM)
    loaded = StrideMpc(GEOM, limb=StackedKernel(limb, _tight_kernel()))
    lo, hi = _tight_kernel().bounds
    u_plain = u_load = None
    for _ in range(30):
        r1 = plain.step(
            xi, np.zeros(3), u_ref, 0.0, 1.0, np.zeros(3) if u_plain is None else u_plain - u_ref
        )
        u_plain = r1.u
        kern = StackedKernel(limb, _tight_kernel(anchor=u_ref if u_load is None else u_load))
        r2 = loaded.step(
            xi,
            np.zeros(3),
            u_ref,
            0.0,
            1.0,
            np.zeros(3) if u_load is None else u_load - u_ref,
            limb=kern,
        )
        assert not r2.fallback
        u_load = r2.u
    g_plain = _tight_kernel().values(u_plain)
    g_load = _tight_kernel().values(u_load)
    assert np.any((g_plain > hi + 1e-6) | (g_plain < lo - 1e-6))
    assert np.all((g_load <= hi + 1e-6) & (g_load >= lo - 1e-6))
    assert u_load[0] < u_plain[0]  # held back: a shorter stride
    torques = np.abs(_tight_kernel().values(u_load)[np.r_[15:27, 42:54]])
    assert torques.max() == pytest.approx(hi[15], abs=1e-4)  # the torque bound binds


def test_feasible_fraction_is_the_edge_of_the_load_bounds():
    from controllers.loads_model import feasible_fraction

    kernel = _tight_kernel()
    lo, hi = kernel.bounds
    u = np.array([0.15, 0.0, 0.0])
    alpha = feasible_fraction(kernel, u)

    def ok(a):
        g = kernel.values(a * u)
        return bool(np.all((g >= lo - 1e-9) & (g <= hi + 1e-9)))

    assert ok(alpha) and not ok(alpha + 2.0 / 256.0)
    assert feasible_fraction(kernel, 0.1 * alpha * u) == 1.0
