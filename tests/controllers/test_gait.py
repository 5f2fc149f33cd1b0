"""Tripod gait: walking rule, joint ranges over whole periods, continuity and suction."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from controllers.gait import STANCE, SWING, GaitConfig, GaitError, TripodGait, swing_profile
from controllers.geometry import TRIPOD_A, TRIPOD_B, RobotGeometry
from controllers.ik import leg_ik
from controllers.limb import LimbBounds, stretch_yaw
from controllers.stride import nominal_model

GEOM = RobotGeometry.from_params()
BOUNDS = LimbBounds.from_geometry(GEOM)
P0 = GEOM.nominal_foot_in_body
A, B = list(TRIPOD_A), list(TRIPOD_B)
TICK = 0.01  # [s] control period
DU_MAX = np.array([0.01, 0.05, 0.02])  # per-tick stride change bounds (S_l, Psi, S_z)


def feasible(u) -> bool:
    ls, q1 = stretch_yaw(np.asarray(u, dtype=float), GEOM)
    g = np.concatenate([ls, q1])
    return bool(np.all(g >= BOUNDS.lower) and np.all(g <= BOUNDS.upper))


def place(pose, pts):
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.stack([c * pts[:, 0] - s * pts[:, 1] + x, s * pts[:, 0] + c * pts[:, 1] + y], 1)


def express(pose, pts):
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    dx, dy = pts[:, 0] - x, pts[:, 1] - y
    return np.stack([c * dx + s * dy, -s * dx + c * dy], 1)


def plan_pose(start, u, g):
    """Eq. 1-2 written out: body at interpolation g of stride u from ``start``."""
    s_l, psi, s_z = u
    return (
        start[0] + g * s_l * math.cos(start[2] + psi),
        start[1] + g * s_l * math.sin(start[2] + psi),
        start[2] + g * s_z,
    )


def feet_in_body_fk(cmd):
    return GEOM.foot_in_body(cmd.q)


strides = st.tuples(st.floats(0.0, 0.3), st.floats(-math.pi, math.pi), st.floats(-0.8, 0.8))
starts = st.tuples(st.floats(-2, 2), st.floats(-2, 2), st.floats(-math.pi, math.pi))


@settings(max_examples=60, deadline=None)
@given(strides, starts, st.floats(0.5, 2.0))
def test_start_semi_period_and_end_configurations(u, start, period):
    assume(feasible(u))
    gait = TripodGait(GEOM)
    gait.start_period(3.0, period, start)
    # Start: every foot at p0 under the body.
    c0 = gait.step(3.0, u)
    assert np.allclose(feet_in_body_fk(c0), P0, atol=1e-9)
    # Semi-period: A at p0 of the end frame, B at p0 of the start frame (Eq. 6-8),
    # written from the frames, expressed in the semi-period body frame.
    cm = gait.step(3.0 + period / 2, u)
    end_pose = plan_pose(start, u, 1.0)
    mid_pose = plan_pose(start, u, 0.5)
    world = place(start, P0[:, :2])
    world[A] = place(end_pose, P0[A, :2])
    expect = express(mid_pose, world)
    fk = feet_in_body_fk(cm)
    assert np.allclose(fk[:, :2], expect, atol=1e-9)
    assert np.allclose(fk[:, 2], -GEOM.height, atol=1e-9)
    # The stretch and yaw of the IK solution are those of Eq. 9-11.
    rho, _ = GEOM.leg_plane_fk(cm.q)
    ls, q1 = stretch_yaw(np.asarray(u), GEOM)
    assert np.allclose(rho, ls, atol=1e-9)
    assert np.allclose(cm.q[:, 0], q1, atol=1e-9)
    # End: every foot at p0 again.
    ce = gait.step(3.0 + period, u)
    assert np.allclose(feet_in_body_fk(ce), P0, atol=1e-9)
    assert np.allclose(ce.body_pose, end_pose, atol=1e-12)


def eq3_integrate(pose, u, g_from, g_to, period, n=8):
    """Eq. 3 integrated by RK4 (``controllers.stride.nominal_model``) with a constant u."""
    z = np.array(pose, dtype=float)
    if g_to <= g_from:
        return z
    h = (g_to - g_from) * period / n
    gd = 1.0 / period
    g = g_from
    for _ in range(n):

        def f(zz, gg):
            return nominal_model(zz, u, gg, gd)

        k1 = f(z, g)
        k2 = f(z + 0.5 * h * k1, g + 0.5 * h * gd)
        k3 = f(z + 0.5 * h * k2, g + 0.5 * h * gd)
        k4 = f(z + h * k3, g + h * gd)
        z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        g += h * gd
    return z


def eq3_plan(start, us, times, period):
    """Planned body at each call time: Eq. 3 with the stride of the previous call."""
    out = []
    z = np.array(start, dtype=float)
    g_prev = 0.0
    u_prev = us[0]
    for uu, tau in zip(us, times, strict=True):
        g = min(max(tau / period, 0.0), 1.0)
        z = eq3_integrate(z, u_prev, g_prev, g, period)
        out.append(z.copy())
        g_prev, u_prev = g, uu
    return np.array(out), z, u_prev, g_prev


def random_walk(rng, u, n):
    """Stride sequence with per-tick changes within the MPC bounds, every u feasible."""
    out = [np.asarray(u, dtype=float)]
    for _ in range(n - 1):
        for _ in range(20):
            cand = out[-1] + rng.uniform(-DU_MAX, DU_MAX)
            cand[0] = max(cand[0], 0.0)
            if feasible(cand):
                break
        else:
            cand = out[-1]
        out.append(cand)
    return np.array(out)


def rollout(gait, t0, period, start, u_ticks, substeps=1):
    """Step through one period; returns the commands and the stride used at each step."""
    cmds, us, times = [], [], []
    n = len(u_ticks)
    gait.start_period(t0, period, start)
    for k in range(n):
        for s in range(substeps):
            t = t0 + k * TICK + s * TICK / substeps
            if t - t0 >= period:
                break
            cmds.append(gait.step(t, u_ticks[k]))
            us.append(u_ticks[k])
            times.append(t - t0)
    return cmds, np.array(us), np.array(times)


def check_stance_fixed(cmds):
    """Every stance interval of every leg keeps its foot fixed in the plane (1e-9 m)."""
    feet = np.array([c.feet_world for c in cmds])
    phase = np.array([c.phase for c in cmds])
    for j in range(6):
        start = None
        for k in range(len(cmds)):
            if phase[k, j] == STANCE:
                if start is None:
                    start = feet[k, j]
                assert np.all(np.abs(feet[k, j] - start) <= 1e-9), (j, k)
                assert feet[k, j, 2] == 0.0
            else:
                start = None


@settings(max_examples=25, deadline=None)
@given(strides, st.floats(0.6, 2.0), st.integers(0, 2**32 - 1))
def test_joint_ranges_over_whole_periods_with_stride_changes(u, period, seed):
    """Acceptance 3, for the part of the walk the limb constraints cover.

    The stride changes every tick within the MPC's bounds while tripod A swings and
    tripod B stands (two consecutive periods, the gait called at five times the tick
    rate); every joint target stays inside its range at the default lift height and
    every stance foot is fixed in the plane (across the period boundary too). Changes
    after A's touch-down are covered by the next test.
    """
    assume(feasible(u))
    rng = np.random.default_rng(seed)
    gait = TripodGait(GEOM)
    start = np.array([0.3, -0.2, 0.4])
    n = int(math.ceil(period / TICK))
    half = int(math.ceil(period / 2 / TICK))
    all_cmds = []
    for _ in range(2):
        first = random_walk(rng, u, half)
        u_ticks = np.concatenate([first, np.repeat(first[-1:], n - half, axis=0)])
        cmds, us, times = rollout(gait, 0.0, period, start, u_ticks, substeps=5)
        all_cmds += cmds
        _, z_last, u_last, g_last = eq3_plan(start, us, times, period)
        start = eq3_integrate(z_last, u_last, g_last, 1.0, period)
        u = u_ticks[-1]
    q = np.array([c.q for c in all_cmds])
    lo, hi = np.asarray(GEOM.joint_lower), np.asarray(GEOM.joint_upper)
    assert np.all(np.isfinite(q))
    assert np.all(q >= lo) and np.all(q <= hi)
    assert all(np.all(c.ik.reachable & c.ik.in_range) for c in all_cmds)
    check_stance_fixed(all_cmds)


@settings(max_examples=25, deadline=None)
@given(strides, st.floats(0.6, 2.0), st.integers(0, 2**32 - 1))
def test_stride_changes_throughout_the_period(u, period, seed):
    """Stride changes at every tick of the whole period.

    Stance feet stay fixed; tripod B (whose footholds the limb constraints of the
    current stride describe at all times) and tripod A while it swings stay in range.
    A's second-half stance is checked against its own latched foothold: its body-frame
    target is exactly the covered one displaced by the move of A's end foothold since
    touch-down, so any excess there comes from the stride change, not the generator.
    """
    assume(feasible(u))
    rng = np.random.default_rng(seed)
    gait = TripodGait(GEOM)
    start = np.array([-1.0, 0.5, -0.3])
    n = int(math.ceil(period / TICK))
    u_ticks = random_walk(rng, u, n)
    cmds, us, times = rollout(gait, 0.0, period, start, u_ticks)
    check_stance_fixed(cmds)
    lo, hi = np.asarray(GEOM.joint_lower), np.asarray(GEOM.joint_upper)
    k_land = int(np.argmax(times >= period / 2))
    plans, _, _, _ = eq3_plan(start, us, times, period)
    # A touches down at exactly T/2, on p0 of the end pose predicted then: the plan of the
    # last call before T/2 continued with that call's stride (in force until T/2).
    u_before = us[k_land - 1]
    g_before = times[k_land - 1] / period
    end_at_land = eq3_integrate(plans[k_land - 1], u_before, g_before, 1.0, period)
    for c, _uu, tau, plan in zip(cmds, us, times, plans, strict=True):
        assert np.all(np.isfinite(c.q))
        legs = B + (A if tau < period / 2 else [])
        assert np.all((c.q[legs] >= lo) & (c.q[legs] <= hi))
        if tau >= period / 2:
            # A stands on p0 of the end frame of the stride at touch-down.
            landed = place(end_at_land, P0[A, :2])
            expect = express(plan, landed)
            target = express(c.body_pose, c.feet_world[A, :2])
            assert np.allclose(target, expect, atol=1e-9)
            # Where the target is reachable the IK solution puts the foot there.
            ok = c.ik.reachable[A]
            assert np.allclose(feet_in_body_fk(c)[A, :2][ok], expect[ok], atol=1e-9)
            flagged = ~(c.ik.in_range & c.ik.reachable)
            assert np.array_equal(
                flagged, np.any(c.ik.range_excess != 0, axis=1) | (c.ik.reach_excess > 0)
            )


def test_stride_outside_the_feasible_region_is_reported():
    # Along leg 1 a stride of 0.4 m stretches leg 1 (swing, ahead) and leg 4 (stance,
    # behind) beyond S_hor,max at the semi-period; a 2.6 rad turn drives every q1 out.
    for u, kind in (((0.4, 0.0, 0.0), "stretch"), ((0.0, 0.0, 2.6), "yaw")):
        assert not feasible(u)
        ls, q1 = stretch_yaw(np.asarray(u), GEOM)
        gait = TripodGait(GEOM)
        gait.start_period(0.0, 1.0, (0.0, 0.0, 0.0))
        flagged = np.zeros(6, dtype=bool)
        for k in range(100):
            c = gait.step(k * TICK, u)
            assert np.all(np.isfinite(c.q))
            flagged |= ~(c.ik.reachable & c.ik.in_range)
        c = gait.step(0.5, u)
        if kind == "stretch":
            over = ls > GEOM.s_hor_max
            assert over[0] and over[3]
            assert np.all(flagged[over])
            # Leg 1 is beyond the leg's reach at the semi-period: reported by how much.
            assert not c.ik.reachable[0] and c.ik.reach_excess[0] > 0.0
        else:
            out = np.abs(q1) > GEOM.joint_upper[0]
            assert np.all(out)
            # q1 is reported as the angle it is, beyond the range, never wrapped into it.
            assert np.allclose(c.q[:, 0], q1, atol=1e-9)
            assert np.all(np.abs(c.ik.range_excess[:, 0]) > 0.0)
            assert np.all(flagged)


def test_default_swing_frame_keeps_stretch_bound_world_frame_overshoots():
    # Stride along leg 1 at the stretch bound (legs 1 and 4 at S_hor,max at T/2).
    s_l = 2.0 * (GEOM.s_hor_max - GEOM.nominal_stretch) - 1e-6
    u = (s_l, GEOM.leg1_azimuth, 0.0)
    assert feasible(u)
    hi3 = GEOM.joint_upper[2]
    worst = {}
    for frame in ("body", "world"):
        gait = TripodGait(GEOM, GaitConfig(swing_frame=frame))
        gait.start_period(0.0, 1.0, (0.0, 0.0, 0.0))
        q3 = np.array([gait.step(t, u).q[:, 2] for t in np.arange(0.0, 1.0, 0.002)])
        worst[frame] = q3.max()
    assert worst["body"] <= hi3
    # Before touch-down the world-frame swing foot is up to 0.0545 S_l ahead of its
    # foothold relative to the body while barely lifted: joint 3 is driven past its range.
    assert worst["world"] > hi3 + 0.05


def test_world_swing_leaves_and_lands_with_zero_velocity_body_swing_moves_with_body():
    u = (0.2, 0.3, 0.2)
    period = 1.0
    eps = 1e-4
    for frame in ("world", "body"):
        gait = TripodGait(GEOM, GaitConfig(swing_frame=frame))
        gait.start_period(0.0, period, (0.0, 0.0, 0.0))
        f0 = gait.step(eps, u).feet_world[A]
        f1 = gait.step(2 * eps, u).feet_world[A]
        v_world = np.linalg.norm(f1 - f0, axis=1) / eps
        b0, b1 = gait.planned_body_pose(eps, u), gait.planned_body_pose(2 * eps, u)
        v_rel = np.linalg.norm(express(b1, f1[:, :2]) - express(b0, f0[:, :2]), axis=1) / eps
        if frame == "world":
            assert np.all(v_world < 1e-2)
        else:
            assert np.all(v_rel < 1e-2)
            assert np.all(v_world > 0.5 * u[0] / period)


def test_swing_profile_shape():
    s = np.linspace(0.0, 1.0, 10001)
    gf, lift = swing_profile(s)
    assert gf[0] == 0.0 and gf[-1] == pytest.approx(1.0, abs=1e-15)
    assert lift[0] == 0.0 and lift[-1] == pytest.approx(0.0, abs=1e-15)
    assert lift[5000] == pytest.approx(1.0)
    dgf, dlift = np.gradient(gf, s), np.gradient(lift, s)
    assert abs(dgf[0]) < 1e-3 and abs(dgf[-1]) < 1e-3
    assert abs(dlift[0]) < 2e-3 and abs(dlift[-1]) < 2e-3
    assert np.all(np.diff(gf) >= 0.0)


def test_phase_and_suction_schedule():
    period, lead, engage = 1.2, 0.05, 0.08
    gait = TripodGait(GEOM, GaitConfig(suction_lead=lead, suction_engage=engage))
    u = (0.1, 0.2, 0.1)
    for t0 in (10.0, 10.0 + period):
        gait.start_period(t0, period, gait.planned_body_pose(t0, u) if t0 > 10 else (0, 0, 0))
        cases = [
            (0.0, SWING, STANCE, 0.0, 1.0),
            (0.3, SWING, STANCE, 0.0, 1.0),
            (0.6 - engage - 1e-6, SWING, STANCE, 0.0, 1.0),
            (0.6 - engage + 1e-6, SWING, STANCE, 1.0, 1.0),  # A engages before landing
            (0.6 - lead - 1e-6, SWING, STANCE, 1.0, 1.0),
            (0.6 - lead + 1e-6, SWING, STANCE, 1.0, 0.0),  # B lets go after A holds
            (0.6 + 1e-9, STANCE, SWING, 1.0, 0.0),
            (0.9, STANCE, SWING, 1.0, 0.0),
            (1.2 - engage + 1e-6, STANCE, SWING, 1.0, 1.0),
            (1.2 - lead - 1e-6, STANCE, SWING, 1.0, 1.0),
            (1.2 - lead + 1e-6, STANCE, SWING, 0.0, 1.0),
        ]
        for tau, ph_a, ph_b, s_a, s_b in cases:
            c = gait.step(t0 + tau, u)
            assert np.all(c.phase[A] == ph_a) and np.all(c.phase[B] == ph_b), tau
            assert np.all(c.suction[A] == s_a) and np.all(c.suction[B] == s_b), tau
            # At every instant at least one whole tripod holds.
            assert np.all(c.suction[A] == 1.0) or np.all(c.suction[B] == 1.0), tau
    c = gait.step(10.0 + 2 * period, u)  # past the end: B landed, A waits for lift-off
    assert np.all(c.phase == STANCE)
    assert np.all(c.suction[B] == 1.0) and np.all(c.suction[A] == 0.0)


def test_stance_feet_do_not_move_when_the_stride_changes():
    gait = TripodGait(GEOM)
    gait.start_period(0.0, 1.0, (0.0, 0.0, 0.0))
    u1, u2 = (0.2, 0.0, 0.0), (0.1, 1.0, -0.3)
    for tau in (0.2, 0.7):
        a = gait.step(tau, u1)
        b = gait.step(tau, u2)
        st_legs = a.phase == STANCE
        assert np.array_equal(a.feet_world[st_legs], b.feet_world[st_legs])
        sw = ~st_legs
        if tau < 0.5:
            # Tripod A's swing follows its new touch-down target (end foothold of u seen
            # from the body predicted at T/2).
            assert np.all(np.linalg.norm(a.feet_world[sw] - b.feet_world[sw], axis=1) > 1e-3)
        else:
            # Tripod B lands on p0 of the end frame: in the body frame its target does not
            # depend on u, and the planned body now is made of the strides already applied
            # (Eq. 3), so a stride change alone does not move it.
            assert np.allclose(a.feet_world[sw], b.feet_world[sw], atol=1e-12)


def swing_speed_bound(u, period, lift):
    """Upper bound [m/s] of a foot target's speed in the plane at constant stride.

    Body: S_l/T translation plus |S_z|/T rotation of feet at most 0.6 m from the centre.
    Relative to the body a swing foot covers at most S_l/2 + 0.21 |S_z| (half the stride
    and half the turn of p0) in T/2 at twice the mean rate (cycloid); the lift peaks at
    pi h / (T/2).
    """
    s_l, _, s_z = u
    body = (s_l + 0.6 * abs(s_z)) / period
    rel = 2.0 * (s_l / 2 + 0.21 * abs(s_z)) / (period / 2)
    return body + rel + 2.0 * math.pi * lift / period


def test_continuity_at_phase_switches_and_period_boundaries():
    rng = np.random.default_rng(11)
    eps = 1e-7
    for _ in range(20):
        while True:
            u = np.array(
                [rng.uniform(0, 0.3), rng.uniform(-math.pi, math.pi), rng.uniform(-0.8, 0.8)]
            )
            if feasible(u):
                break
        period = rng.uniform(0.6, 2.0)
        gait = TripodGait(GEOM)
        start = rng.uniform(-1, 1, 3)
        gait.start_period(0.0, period, start)
        vmax = swing_speed_bound(u, period, gait.config.lift_height)
        for t_sw in (period / 2,):
            f0 = gait.step(t_sw - eps, u).feet_world
            f1 = gait.step(t_sw, u).feet_world
            assert np.max(np.linalg.norm(f1 - f0, axis=1)) <= vmax * eps + 1e-12
        before = gait.step(period - eps, u)
        # Next period from a measured pose off the plan (physics): the body-frame targets
        # (IK on the planned body) are continuous, so are the joint targets.
        measured = np.array(plan_pose(start, u, 1.0)) + rng.normal(scale=[0.02, 0.02, 0.05])
        gait.start_period(period, period, measured)
        after = gait.step(period, u)
        fk0, fk1 = feet_in_body_fk(before), feet_in_body_fk(after)
        assert np.max(np.linalg.norm(fk1 - fk0, axis=1)) <= vmax * eps + 1e-9
        assert np.max(np.abs(after.q - before.q)) < 1e-4
        # Kinematic mode: the IK runs on the caller's pose, which starts the next period,
        # so the feet stay where they are in the plane.
        gait2 = TripodGait(GEOM)
        gait2.start_period(0.0, period, start)
        b2 = gait2.step(period - eps, u, body_pose=measured)
        gait2.start_period(period, period, measured)
        a2 = gait2.step(period, u, body_pose=measured)
        assert np.max(np.linalg.norm(a2.feet_world - b2.feet_world, axis=1)) <= vmax * eps + 1e-12
        assert np.max(np.abs(a2.q - b2.q)) < 1e-4


@settings(max_examples=20, deadline=None)
@given(strides, st.floats(0.6, 2.0), st.integers(0, 2**32 - 1))
def test_per_tick_jumps_are_bounded_by_motion_and_stride_change(u, period, seed):
    assume(feasible(u))
    rng = np.random.default_rng(seed)
    n = int(math.ceil(period / TICK))
    u_ticks = random_walk(rng, u, 2 * n)
    gait = TripodGait(GEOM)
    start = np.zeros(3)
    cmds, us = [], []
    for p in range(2):
        c, uu, times = rollout(gait, p * period, period, start, u_ticks[p * n : (p + 1) * n])
        cmds += c
        us += list(uu)
        # The next period starts where the plan (Eq. 3 along the applied strides) ends.
        _, z_last, u_last, g_last = eq3_plan(start, uu, times, period)
        start = eq3_integrate(z_last, u_last, g_last, 1.0, period)
    feet = np.array([c.feet_world for c in cmds])
    us = np.array(us)
    for k in range(1, len(cmds)):
        du = np.abs(us[k] - us[k - 1])
        s_l = max(us[k][0], us[k - 1][0])
        speed = max(
            swing_speed_bound(us[k], period, 0.03), swing_speed_bound(us[k - 1], period, 0.03)
        )
        # A stride change moves the end foothold and the planned body by at most
        # |dS_l| + S_l |dPsi| + 0.6 |dS_z| each; the swing foot depends on both.
        u_part = 3.0 * (du[0] + s_l * du[1] + 0.6 * du[2])
        jump = np.linalg.norm(feet[k] - feet[k - 1], axis=1)
        assert np.all(jump <= speed * TICK + u_part + 1e-9), k


def test_planned_body_pose_is_eq1_eq2():
    gait = TripodGait(GEOM)
    start = (0.4, -0.7, 2.0)
    gait.start_period(5.0, 1.5, start)
    u = (0.18, -0.4, 0.3)
    for tau in (0.0, 0.3, 0.75, 1.5, 2.0):
        g = min(tau / 1.5, 1.0)
        assert np.allclose(gait.planned_body_pose(5.0 + tau, u), plan_pose(start, u, g))
    c = gait.step(5.3, u, body_pose=gait.planned_body_pose(5.3, u))
    d = gait.step(5.3, u)
    assert np.allclose(c.q, d.q, atol=1e-12)


def test_configuration_errors():
    with pytest.raises(GaitError, match="lift_height"):
        GaitConfig(lift_height=-0.01)
    with pytest.raises(GaitError, match="swing_frame"):
        GaitConfig(swing_frame="hip")
    with pytest.raises(GaitError, match="suction_engage"):
        GaitConfig(suction_lead=0.05, suction_engage=0.04)
    gait = TripodGait(GEOM, GaitConfig(suction_lead=0.3, suction_engage=0.31))
    with pytest.raises(GaitError, match="step called before start_period"):
        gait.step(0.0, (0.1, 0.0, 0.0))
    with pytest.raises(GaitError, match="period"):
        gait.start_period(0.0, 0.5, (0.0, 0.0, 0.0))


@settings(max_examples=20, deadline=None)
@given(strides, st.floats(0.6, 2.0), st.integers(0, 2**32 - 1))
def test_swing_rides_on_the_callers_body_pose(u, period, seed):
    """With an explicit body pose off the plan, swing legs keep the covered segment.

    The pose is the plan plus a smooth drift (as the kinematic plant's integrated pose);
    the swing feet's body-frame targets are the segment from the lift-off foothold (seen
    from the pose at lift-off) to the touch-down target (end foothold seen from the
    planned body at touch-down), so swing joints stay in range; stance feet stay fixed.
    """
    assume(feasible(u))
    rng = np.random.default_rng(seed)
    amp = rng.uniform(-1, 1, 3) * np.array([0.03, 0.03, 0.06])
    start = np.zeros(3)
    gait = TripodGait(GEOM)
    gait.start_period(0.0, period, start)
    n = int(math.ceil(period / TICK))
    cmds = []
    lo, hi = np.asarray(GEOM.joint_lower), np.asarray(GEOM.joint_upper)
    lift_off = {}
    for k in range(n):
        t = k * TICK
        pose = np.array(plan_pose(start, u, t / period)) + amp * math.sin(math.pi * t / period)
        c = gait.step(t, u, body_pose=pose)
        cmds.append(c)
        sw = c.phase == SWING
        trip = 0 if t < period / 2 else 1
        legs = (A, B)[trip]
        assert np.array_equal(np.flatnonzero(sw), legs)
        rel = express(pose, c.feet_world[legs, :2])
        if trip not in lift_off:
            prev = cmds[-2].feet_world[legs, :2] if len(cmds) > 1 else c.feet_world[legs, :2]
            lift_off[trip] = express(pose, prev)
        td_pose = plan_pose(start, u, 0.5 * (trip + 1))
        td = express(td_pose, place(plan_pose(start, u, 1.0), P0[legs, :2]))
        s = (t - trip * period / 2) / (period / 2)
        gf = s - math.sin(2 * math.pi * s) / (2 * math.pi)
        assert np.allclose(rel, lift_off[trip] + gf * (td - lift_off[trip]), atol=1e-9)
        # The segment's far end is covered by the constraints; its near end is where the
        # stance foot was under the drifting pose: if that was in range, so is the swing.
        start_feet = np.tile(P0, (1, 1))
        start_feet[legs, :2] = lift_off[trip]
        if np.all(leg_ik(start_feet, GEOM).in_range[legs]):
            assert np.all((c.q[legs] >= lo) & (c.q[legs] <= hi))
    check_stance_fixed(cmds)
