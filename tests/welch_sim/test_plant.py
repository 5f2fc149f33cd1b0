"""The plants' integration of one control period, against independent computations."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from controllers.geometry import RobotGeometry
from controllers.ik import clamp_to_limits
from controllers.interface import Action, Observation, Task
from controllers.paper import StrideGaitController
from controllers.planning import Segmentation
from controllers.references import LineReference
from controllers.stride import gamma_b
from welch_sim.plant import KinematicPlant, PhysicsPlant

GEOM = RobotGeometry.from_params()
TS = 0.01


def test_kinematic_plant_step_equals_an_ode_solution_of_eq3():
    """Eq. 3 (restated here) integrated by an adaptive solver with the stride held over
    every tick, against the plant's one-evaluation step, over two stride periods with a
    stride that changes at every tick."""
    rng = np.random.default_rng(4)
    z0 = np.array([0.3, -0.2, 0.4])
    plant = KinematicPlant(GEOM, TS)
    plant.reset(z0)
    z_ode = z0.copy()
    t = 0.0
    for period in (0.8, 0.62):
        t0 = t
        n = int(round(period / TS))
        for _ in range(n):
            u = np.array([0.15, 0.3, 0.1]) + rng.normal(scale=[0.02, 0.1, 0.05])

            def eq3(tt, z, u=u, t0=t0, period=period):
                g, gd = (tt - t0) / period, 1.0 / period
                a = z[2] - g * u[2] + u[1]
                return [gd * u[0] * math.cos(a), gd * u[0] * math.sin(a), gd * u[2]]

            sol = solve_ivp(eq3, (t, t + TS), z_ode, rtol=1e-12, atol=1e-14)
            z_ode = sol.y[:, -1]
            g, gd = gamma_b(t - t0, period)
            plant.apply(t, Action(q=np.zeros((6, 4)), suction=np.ones(6), stride=(u, g, gd)))
            t += TS
            assert np.max(np.abs(plant.pose() - z_ode)) < 1e-10
    assert np.linalg.norm(plant.pose()[:2] - z0[:2]) > 0.1  # it really walked


class _Fixed:
    """A stride policy returning the strides it is handed."""

    def __init__(self):
        self.u = np.zeros(3)

    def reset(self, observation, task):
        pass

    def stride(self, observation, context):
        return self.u, {}


def _task(period_times, targets_at="end") -> Task:
    times = np.asarray(period_times, dtype=float)
    ref = LineReference(start=(0.0, 0.0), velocity=(0.1, 0.0), duration=float(times[-1]))
    poses = np.asarray(ref.sample(times)[0], dtype=float)
    seg = Segmentation(times=times, poses=poses, periods=np.diff(times), stride_length=0.1)
    return Task(
        reference=ref,
        segmentation=seg,
        period_times=times,
        stride_length=0.1,
        ts=TS,
        t0=0.0,
        duration=float(times[-1]),
        targets_at=targets_at,
    )


def _observe(plant, t, task, pose=None) -> Observation:
    m = plant.sense()
    i = task.period_at(t)
    return Observation(
        t=t,
        pose=m.pose if pose is None else pose,
        reference=np.zeros(3),
        key_point=np.zeros(3),
        period=i,
        gamma=task.gamma(t, i)[0],
        height=m.height,
        normal=m.normal,
        joints=m.joints,
        joint_velocities=m.joint_velocities,
        cups=m.cups,
    )


def test_physics_plant_ramps_to_the_gaits_targets_of_every_physics_step():
    """The servos get the straight line from the gait's targets at t to those at t + ts.

    Expectation: the gait asked at every physics step instant (a copy of it, so the
    controller's own gait is untouched) — what a plant calling the gait at every step
    would send. The ramp ends exactly on the gait's targets at the tick end and stays
    within the interpolation error of a swing (ts^2 q'' / 8, well below 2 mrad)
    elsewhere. Without the surface feedback, whose update at a tick start is blended in
    over the tick by the ramp (and would be a step for a gait asked at every physics
    step).
    """
    plant = PhysicsPlant(GEOM, TS, "floor")
    plant.reset(np.zeros(3), settle=0.2)
    period = 0.8
    policy = _Fixed()
    ctrl = StrideGaitController(GEOM, policy, surface_feedback=False)
    task = _task([0.0, period])
    ctrl.reset(_observe(plant, 0.0, task, np.zeros(3)), task)
    sent = []
    plant.disturbance_hooks.append(
        lambda p, t: sent.append(p.data.ctrl[p.act_q.ravel()].reshape(6, 4).copy())
    )
    u = np.array([0.15, 0.2, 0.05])
    policy.u = u
    h = plant.model.opt.timestep
    worst = 0.0
    for k in range(int(round(period / TS))):
        t = k * TS
        obs = _observe(plant, t, task, np.zeros(3) if k == 0 else None)
        ctx = ctrl.begin_tick(obs)
        twin = copy.deepcopy(ctrl.gait)
        action = ctrl.finish_tick(obs, ctx, u)
        sent.clear()
        tick = plant.apply(t, action)
        assert len(sent) == plant.nsub
        for s, q in enumerate(sent):
            want = clamp_to_limits(twin.step(t + (s + 1) * h, u).q, GEOM)[0]
            err = float(np.max(np.abs(q - want)))
            if s == plant.nsub - 1:
                assert err < 1e-12
            worst = max(worst, err)
        assert np.array_equal(sent[-1], tick.q_command)
    assert 1e-6 < worst < 2e-3  # the swing legs move between the ticks


def test_physics_plant_moves_the_plan_with_the_stride_of_the_tick():
    """Over tick k the gait's planned body moves with u_k (Eq. 3, restated here), as the
    MPC's model assumes, also when the stride changes at every tick and across a new
    stride period; the first tick of a period reports that period's phases."""
    plant = PhysicsPlant(GEOM, TS, "floor")
    plant.reset(np.zeros(3), settle=0.2)
    policy = _Fixed()
    ctrl = StrideGaitController(GEOM, policy)
    task = _task([0.0, 0.6, 1.3])
    ctrl.reset(_observe(plant, 0.0, task, np.zeros(3)), task)
    gait = ctrl.gait
    rng = np.random.default_rng(7)
    t = 0.0
    for period in (0.6, 0.7):
        t0 = t
        for k in range(int(round(period / TS))):
            u = np.array([0.15, 0.2, 0.05]) + rng.normal(scale=[0.02, 0.05, 0.02])
            obs = _observe(plant, t, task, np.zeros(3) if t == 0.0 else None)
            ctx = ctrl.begin_tick(obs)
            assert ctx.new_period == (k == 0)
            b = gait.planned_body_pose(t, u)  # the plan at t (the last call was at t)
            g, gd = (t - t0) / period, 1.0 / period
            a = b[2] - g * u[2] + u[1]
            want = b + TS * gd * np.array([u[0] * math.cos(a), u[0] * math.sin(a), u[2]])
            action = ctrl.finish_tick(obs, ctx, u)
            plant.apply(t, action)
            t += TS
            assert np.max(np.abs(gait.planned_body_pose(t, u) - want)) < 1e-12
            if k == 0:  # tripod A (legs 1, 3, 5) lifts off at the period start
                phase = action.diagnostics["phase"]
                assert phase[[0, 2, 4]].tolist() == [1, 1, 1], phase


def test_physics_plant_keeps_the_state_after_every_physics_step():
    """The joints, joint rates and sensor readings of every step of a tick are those the
    data holds after that step: read by a hook just before the next step (and after the
    tick for the last), through the data's own attributes."""
    from welch_sim.model import joint_dof_adr

    plant = PhysicsPlant(GEOM, TS, "floor")
    plant.reset(np.zeros(3), settle=0.1)
    dof = np.asarray(joint_dof_adr(plant.model)).reshape(6, 4)
    seen = []

    def grab(p, t):
        d = p.data
        seen.append((d.qpos[p.qadr].copy(), d.qvel[dof].copy(), d.sensordata.copy()))

    plant.disturbance_hooks.append(grab)
    q = np.zeros((6, 4))
    q[:, 1] = 0.2  # every femur up: the joints move in every step
    for k in range(2):
        seen.clear()
        tick = plant.apply(k * TS, Action(q=q, suction=np.ones(6)))
        d = plant.data
        after = seen[1:] + [(d.qpos[plant.qadr], d.qvel[dof], d.sensordata)]
        assert len(after) == plant.nsub
        for s, (qs, qds, sens) in enumerate(after):
            assert np.array_equal(tick.q_steps[s], qs)
            assert np.array_equal(tick.qd_steps[s], qds)
            assert np.array_equal(tick.sensors[s], sens)
        assert not np.array_equal(tick.q_steps[0], tick.q_steps[-1])
    ctrl = plant.data.ctrl[plant.act_q.ravel()].reshape(6, 4)
    assert np.array_equal(ctrl, clamp_to_limits(q, GEOM)[0])


def test_physics_plant_cup_contacts_are_the_cups_in_any_contact():
    """Each cup body's flag against a loop over MuJoCo's contacts one by one (either geom
    of a contact on the cup's body), standing and with two feet lifted."""
    plant = PhysicsPlant(GEOM, TS, "floor")
    plant.reset(np.zeros(3), settle=0.2)
    m, d = plant.model, plant.data
    q = np.zeros((6, 4))
    q[[0, 3], 1] = 0.6  # legs 1 and 4 lift their feet
    for k in range(30):
        suction = np.ones(6)
        suction[[0, 3]] = 0.0
        plant.apply(k * TS, Action(q=q, suction=suction))
    want = np.zeros(6, dtype=bool)
    for i in range(d.ncon):
        c = d.contact[i]
        for g in (c.geom1, c.geom2):
            body = int(m.geom_bodyid[g])
            if body in plant.cup_bodies:
                want[list(plant.cup_bodies).index(body)] = True
    got = plant.cup_contacts()
    assert np.array_equal(got, want)
    assert not got[0] and not got[3] and got[[1, 2, 4, 5]].all()


def test_physics_plant_divergence_check_on_huge_and_non_finite_coordinates():
    """Finite coordinates, however large, are not a divergence; one NaN or infinity is."""
    plant = PhysicsPlant(GEOM, TS, "floor")
    plant.reset(np.zeros(3), settle=0.0)
    q = plant.data.qpos
    assert not plant.diverged()
    saved = q.copy()
    q[7:10] = 1.7e308  # finite, however large
    assert not plant.diverged()
    for bad in (np.nan, np.inf, -np.inf):
        q[:] = saved
        q[12] = bad
        assert plant.diverged()
    q[:] = saved
    assert not plant.diverged()


def test_the_servo_lead_sends_the_gaits_targets_ahead_by_their_rate():
    """``servo_lead`` (per joint kind): the targets sent are the gait's at the tick end
    plus lead / ts times their change over the tick (the gait asked itself, on a copy),
    the ramp's start likewise on a fresh period; the gait's own plan is untouched."""
    lead = np.array([0.004, 0.005, 0.006, 0.015])
    plant = PhysicsPlant(GEOM, TS, "floor")
    plant.reset(np.zeros(3), settle=0.2)
    policy = _Fixed()
    ctrl = StrideGaitController(GEOM, policy, surface_feedback=False, servo_lead=lead)
    task = _task([0.0, 0.8])
    ctrl.reset(_observe(plant, 0.0, task, np.zeros(3)), task)
    u = np.array([0.15, 0.2, 0.05])
    policy.u = u
    for k in range(30):
        t = k * TS
        obs = _observe(plant, t, task, np.zeros(3) if k == 0 else None)
        ctx = ctrl.begin_tick(obs)
        twin = copy.deepcopy(ctrl.gait)
        now, end = twin.step(t, u).q, twin.step(t + TS, u).q
        action = ctrl.finish_tick(obs, ctx, u)
        np.testing.assert_allclose(action.q, end + lead / TS * (end - now), atol=1e-12)
        if action.q_from is not None:
            np.testing.assert_allclose(action.q_from, now + lead / TS * (end - now), atol=1e-12)
        plant.apply(t, action)
    assert np.abs(end - now).max() > 1e-3  # the legs moved over the last tick


def test_a_servo_lead_of_its_lag_removes_a_position_servos_lag():
    """One joint with the position servo of models/welch/params.toml (MuJoCo's position
    actuator, kp and kv, the joint's armature and damping; the welch model's step h and
    integrator) follows a target ramp at r, each step's target the ramp's value at the
    step's end (as the plant's ramp does). The semi-implicit step, (J + h c) v' = J v +
    h kp (u - q), q' = q + h v', c = kv + damping, settles at v = r with
    u - q = c r / kp, i.e. at the lag (c / kp - h) r behind the ramp (c r / kp as h -> 0,
    the continuous servo's). With the target sent (c / kp - h) ahead the lag is gone.
    The realistic scenarios' ``servo_lead`` is that lag for q1-q3 and for q4 (cup_kp)."""
    import mujoco

    from welch_sim.model.params import model_params
    from welch_sim.scenario import load_scenario

    a = model_params().actuator
    welch = PhysicsPlant(GEOM, TS, "floor").model.opt
    assert welch.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    h = float(welch.timestep)
    lead_of = {}
    for kind, kp in (("q1-q3", a.kp), ("q4", a.cup_kp)):
        xml = f"""<mujoco><option timestep="{h}" integrator="implicitfast" gravity="0 0 0"/>
          <worldbody><body><joint name="j" type="hinge" axis="0 0 1"
          armature="{a.armature}" damping="{a.damping}"/>
          <geom type="sphere" size="0.01" mass="1e-6"/></body></worldbody>
          <actuator><position joint="j" kp="{kp}" kv="{a.kv}"/></actuator></mujoco>"""
        m = mujoco.MjModel.from_xml_string(xml)
        c = a.kv + a.damping
        lag = (c / kp - h) * 1.0  # [rad] at r = 1 rad/s
        lead_of[kind] = c / kp - h
        got = []
        for lead in (0.0, c / kp - h):
            d = mujoco.MjData(m)
            for _ in range(2000):  # 4 s: many time constants (c / kp, J / c)
                d.ctrl[0] = d.time + h + lead
                mujoco.mj_step(m, d)
            got.append(d.time - d.qpos[0])
        assert got[0] == pytest.approx(lag, rel=1e-6)
        assert abs(got[1]) < 1e-6 * lag
    for name in ("realistic_floor", "realistic_wall"):
        lead = load_scenario(name).controller.servo_lead
        assert lead == pytest.approx([lead_of["q1-q3"]] * 3 + [lead_of["q4"]], rel=1e-6)


def test_base_frame_is_the_base_body_seen_from_the_support_site():
    """``base_frame()`` against MuJoCo's own kinematics: the base body's world pose
    (``xpos``, ``xmat`` after ``mj_forward``) expressed in the ``support`` site's world
    frame (``site_xpos``, ``site_xmat``), on the wall after a few ticks; copies, so a
    caller cannot change the plant's cached frame."""
    import mujoco

    plant = PhysicsPlant(GEOM, TS, "wall", 0.002)
    plant.reset((0.1, -0.2, 0.3), settle=0.2)
    for k in range(3):
        plant.apply(k * TS, Action(q=np.zeros((6, 4)), suction=np.ones(6)))
    m, d = plant.model, plant.data
    mujoco.mj_forward(m, d)
    sid = m.site("support").id
    r_site = d.site_xmat[sid].reshape(3, 3)
    rot, pos = plant.base_frame()
    np.testing.assert_allclose(rot, r_site.T @ d.xmat[plant.base].reshape(3, 3), atol=1e-12)
    np.testing.assert_allclose(pos, r_site.T @ (d.xpos[plant.base] - d.site_xpos[sid]), atol=1e-12)
    assert plant.pose()[:2] == pytest.approx(pos[:2], abs=1e-12)
    rot[:] = 0.0
    pos[:] = 0.0
    again_rot, again_pos = plant.base_frame()
    assert np.abs(again_rot).max() > 0.5 and np.abs(again_pos).max() > 0.05
