"""The WelCH MuJoCo model: structure against Table 1, kinematics, and physics of the scenes.

Expected values come from the paper's Table 1 (written here, not read from the parameter
file), closed-form geometry written in this file, and explicit simulations.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from controllers.geometry import RobotGeometry
from controllers.params import load_params
from welch_sim import model as wm

# Table 1 of the paper.
R_BODY = 0.18
L1, L2, L3, L4 = 0.09, 0.15, 0.16, 0.15
RANGES = {
    1: (-math.pi / 3, math.pi / 3),
    2: (-math.pi / 2, math.pi / 2),
    3: (-math.pi / 4, 4 * math.pi / 9),
    4: (-math.pi / 2, math.pi / 2),
}
HOME_HEIGHT = L3 + L4  # 0.31 m
GRAVITY = 9.81
SCENES = ("floor", "wall")


@pytest.fixture(scope="module")
def models() -> dict[str, mujoco.MjModel]:
    return {name: wm.load_scene(name) for name in SCENES}


def _warnings(data: mujoco.MjData) -> dict[str, int]:
    return {
        mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number
    }


def _home(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    wm.reset_to_home(model, data)
    return data


# ---- 1. compile, step under random controls, everything named ---------------------------
@pytest.mark.parametrize("scene", SCENES)
def test_scene_steps_under_random_controls_without_warnings(models, scene):
    model = models[scene]
    data = _home(model)
    rng = np.random.default_rng(7)
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    assert np.all(model.actuator_ctrllimited == 1)
    hold = 25  # steps each random target is held (50 ms)
    for i in range(int(round(2.0 / model.opt.timestep))):
        if i % hold == 0:
            data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data)
    assert _warnings(data) == {}
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))


@pytest.mark.parametrize("scene", SCENES)
def test_every_element_is_named(models, scene):
    model = models[scene]
    for objtype, count in (
        (mujoco.mjtObj.mjOBJ_JOINT, model.njnt),
        (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu),
        (mujoco.mjtObj.mjOBJ_BODY, model.nbody),
        (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
        (mujoco.mjtObj.mjOBJ_SITE, model.nsite),
        (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor),
    ):
        names = [mujoco.mj_id2name(model, objtype, i) for i in range(count)]
        assert all(names), f"unnamed {objtype.name}: {names.index(None)}"
        assert len(set(names)) == len(names)


# ---- 2. names, counts, ranges, lengths against Table 1 ----------------------------------
def test_joints_match_table_1(models):
    model = models["floor"]
    hinge = [i for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    free = [i for i in range(model.njnt) if model.jnt_type[i] == mujoco.mjtJoint.mjJNT_FREE]
    assert len(hinge) == 24 and len(free) == 1 and model.njnt == 25
    assert model.joint(free[0]).name == "root"
    assert model.body(model.jnt_bodyid[free[0]]).name == "base"
    expected = {f"leg{j}_q{k}" for j in range(1, 7) for k in range(1, 5)}
    assert {model.joint(i).name for i in hinge} == expected
    for j in range(1, 7):
        for k in range(1, 5):
            jnt = model.joint(f"leg{j}_q{k}")
            assert jnt.limited[0] == 1
            np.testing.assert_allclose(jnt.range, RANGES[k], atol=1e-10)
            act = model.actuator(f"leg{j}_q{k}")
            assert act.trnid[0] == jnt.id
            np.testing.assert_allclose(act.ctrlrange, RANGES[k], atol=1e-10)
            axis = (0, 0, 1) if k == 1 else (0, -1, 0)
            np.testing.assert_allclose(jnt.axis, axis, atol=1e-12)


def test_link_lengths_match_table_1(models):
    model = models["floor"]
    for j in range(1, 7):
        alpha = (j - 1) * math.pi / 3

        def pos(body: str, _j: int = j) -> np.ndarray:
            return np.asarray(model.body(f"leg{_j}_{body}").pos)

        np.testing.assert_allclose(
            pos("coxa"), [R_BODY * math.cos(alpha), R_BODY * math.sin(alpha), 0], atol=1e-10
        )
        np.testing.assert_allclose(np.linalg.norm(pos("femur")), L1, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(pos("tibia")), L2, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(pos("shank")), L3, atol=1e-12)
        np.testing.assert_allclose(np.linalg.norm(pos("cup")), L4, atol=1e-12)
        # The foot site is the cup body's origin: the end of link 4.
        np.testing.assert_allclose(model.site(f"leg{j}_foot").pos, 0.0, atol=1e-12)


def test_interfaces_the_runner_uses(models):
    for model in models.values():
        qadr = wm.joint_qpos_adr(model)
        assert qadr.shape == (6, 4) and len(set(qadr.ravel())) == 24
        pos_ids = wm.position_actuator_ids(model)
        assert [model.actuator(i).name for i in pos_ids[2]] == [f"leg3_q{k}" for k in range(1, 5)]
        suction = wm.suction_actuator_ids(model)
        for j, a in enumerate(suction, start=1):
            assert model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_BODY
            assert model.actuator_trnid[a, 0] == model.body(f"leg{j}_cup").id
            np.testing.assert_allclose(model.actuator_ctrlrange[a], (0.0, 1.0))
        feet = wm.foot_site_ids(model)
        assert [model.site_bodyid[s] for s in feet] == list(wm.cup_body_ids(model))
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "track") >= 0
        assert model.opt.timestep == 0.002
        assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 720


# ---- 3. forward kinematics three ways ----------------------------------------------------
def closed_form_feet(q: np.ndarray) -> np.ndarray:
    """Feet in the body frame by composing the leg's rotations and translations.

    Written from the conventions (joint 1 about z at the hip, joints 2-4 about -y, links 1,
    2 along x and links 3, 4 along -z at zero): independent of controllers.geometry.
    """

    def rz(a: float) -> np.ndarray:
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])

    def r_minus_y(a: float) -> np.ndarray:  # rotation by a about -y
        c, s = math.cos(a), math.sin(a)
        return np.array([[c, 0, -s], [0, 1, 0], [s, 0, c]])

    feet = np.zeros((6, 3))
    for j in range(6):
        alpha = j * math.pi / 3
        rot = rz(alpha) @ rz(q[j, 0])
        p = np.array([R_BODY * math.cos(alpha), R_BODY * math.sin(alpha), 0.0])
        p = p + rot @ [L1, 0, 0]
        rot = rot @ r_minus_y(q[j, 1])
        p = p + rot @ [L2, 0, 0]
        rot = rot @ r_minus_y(q[j, 2])
        p = p + rot @ [0, 0, -L3]
        rot = rot @ r_minus_y(q[j, 3])
        feet[j] = p + rot @ [0, 0, -L4]
    return feet


def _random_configs(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo = np.array([RANGES[k][0] for k in range(1, 5)])
    hi = np.array([RANGES[k][1] for k in range(1, 5)])
    return rng.uniform(lo, hi, size=(n, 6, 4))


def test_closed_form_in_test_matches_itself_at_home():
    feet = closed_form_feet(np.zeros((6, 4)))
    alpha = np.arange(6) * math.pi / 3
    r = R_BODY + L1 + L2
    np.testing.assert_allclose(feet[:, 0], r * np.cos(alpha), atol=1e-12)
    np.testing.assert_allclose(feet[:, 1], r * np.sin(alpha), atol=1e-12)
    np.testing.assert_allclose(feet[:, 2], -HOME_HEIGHT, atol=1e-12)


def test_forward_kinematics_mujoco_urdf_closed_form_agree(models):
    yourdfpy = pytest.importorskip("yourdfpy")
    model = models["floor"]
    data = mujoco.MjData(model)
    qadr = wm.joint_qpos_adr(model)
    feet_ids = wm.foot_site_ids(model)
    urdf = yourdfpy.URDF.load(
        str(wm.MODEL_DIR / "welch.urdf"), build_scene_graph=True, load_meshes=False
    )
    names = [f"leg{j}_q{k}" for j in range(1, 7) for k in range(1, 5)]
    geo = RobotGeometry.from_params(load_params())
    worst = 0.0
    for q in _random_configs(200, seed=3):
        expected = closed_form_feet(q)
        # MuJoCo, base at the world origin with identity orientation.
        data.qpos[:] = 0.0
        data.qpos[3] = 1.0
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        feet_mj = data.site_xpos[feet_ids]
        # URDF through yourdfpy.
        urdf.update_cfg(dict(zip(names, q.ravel(), strict=True)))
        feet_urdf = np.array(
            [urdf.get_transform(f"leg{j}_foot", "base")[:3, 3] for j in range(1, 7)]
        )
        for got in (feet_mj, feet_urdf, geo.foot_in_body(q)):
            worst = max(worst, float(np.abs(got - expected).max()))
    assert worst < 1e-6


# ---- 4. floor: home pose held ------------------------------------------------------------
def test_floor_home_pose_is_held_for_5_s(models):
    model = models["floor"]
    data = _home(model)
    qadr = wm.joint_qpos_adr(model)
    lo = np.array([RANGES[k][0] for k in range(1, 5)])
    hi = np.array([RANGES[k][1] for k in range(1, 5)])
    feet = wm.foot_site_ids(model)
    cups = set(wm.cup_body_ids(model))
    floor = model.geom("floor").id
    np.testing.assert_allclose(data.ctrl[wm.suction_actuator_ids(model)], 1.0)
    heights, worst_out, foot_z = [], 0.0, []
    for i in range(int(round(5.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
        heights.append(data.qpos[2])
        q = data.qpos[qadr]
        worst_out = max(worst_out, float(np.max(lo - q)), float(np.max(q - hi)))
        foot_z.append(data.site_xpos[feet, 2].copy())
        if i % 50 == 49:
            touching = set()
            for c in data.contact[: data.ncon]:
                if c.exclude == 0 and floor in (c.geom1, c.geom2):
                    touching.add(model.geom_bodyid[c.geom2 if c.geom1 == floor else c.geom1])
            assert cups <= touching, f"t={data.time:.2f}: cups off the floor"
    heights = np.asarray(heights)
    assert np.max(np.abs(heights - HOME_HEIGHT)) < 0.01
    assert worst_out < 1e-3
    assert np.max(foot_z) < 1e-3  # no face lifts off (positive = above the floor)
    assert _warnings(data) == {}


# ---- 5. wall: suction holds, no suction falls ---------------------------------------------
def _wall_run(model, duration, suction):
    data = _home(model)
    data.ctrl[wm.suction_actuator_ids(model)] = suction
    n = int(round(duration / model.opt.timestep))
    base = np.zeros((n, 3))
    for i in range(n):
        mujoco.mj_step(model, data)
        base[i] = data.qpos[:3]
    return data, base


def test_wall_scene_is_a_vertical_wall_with_the_robot_on_it(models):
    model = models["wall"]
    data = _home(model)
    pos, rot = wm.support_frame(model)
    g = model.opt.gravity / np.linalg.norm(model.opt.gravity)
    np.testing.assert_allclose(g, [0, 0, -1])
    assert abs(rot[:, 2] @ g) < 1e-12  # normal horizontal: the wall is vertical
    np.testing.assert_allclose(rot[:, 1], [0, 0, 1], atol=1e-12)  # support y up
    np.testing.assert_allclose(data.qpos[:3], pos + rot @ [0, 0, HOME_HEIGHT], atol=1e-12)
    body_rot = data.xmat[wm.base_body_id(model)].reshape(3, 3)
    np.testing.assert_allclose(body_rot, rot, atol=1e-12)
    # Every cup face lies on the wall plane.
    feet = data.site_xpos[wm.foot_site_ids(model)]
    np.testing.assert_allclose((feet - pos) @ rot[:, 2], 0.0, atol=1e-9)


def test_floor_support_frame_is_the_world(models):
    pos, rot = wm.support_frame(models["floor"])
    np.testing.assert_allclose(pos, 0.0)
    np.testing.assert_allclose(rot, np.eye(3))


def test_wall_hold_with_suction_drifts_less_than_2_mm(models):
    model = models["wall"]
    data, base = _wall_run(model, 11.0, suction=1.0)
    i1 = int(round(1.0 / model.opt.timestep))
    drift = np.linalg.norm(base[i1:] - base[i1], axis=1).max()
    assert drift < 2e-3
    assert _warnings(data) == {}


def test_wall_without_suction_falls_off(models):
    model = models["wall"]
    data, base = _wall_run(model, 1.5, suction=0.0)
    start = base[0]
    assert start[2] - base[-1, 2] > 0.5  # dropped more than half a metre
    # No cup is left on the glass.
    pos, rot = wm.support_frame(model)
    off = (data.site_xpos[wm.foot_site_ids(model)] - pos) @ rot[:, 2]
    assert np.all(off > 0.05)


@pytest.mark.parametrize("tripod", [(0, 2, 4), (1, 3, 5)])
def test_wall_one_tripod_of_suction_holds(models, tripod):
    model = models["wall"]
    data = _home(model)
    ids = wm.suction_actuator_ids(model)
    data.ctrl[ids] = 0.0
    data.ctrl[ids[list(tripod)]] = 1.0
    n1, n = int(round(1.0 / model.opt.timestep)), int(round(4.0 / model.opt.timestep))
    for _ in range(n1):
        mujoco.mj_step(model, data)
    p1 = data.qpos[:3].copy()
    drift = 0.0
    for _ in range(n - n1):
        mujoco.mj_step(model, data)
        drift = max(drift, float(np.linalg.norm(data.qpos[:3] - p1)))
    assert drift < 2e-3


def test_wall_tripod_with_too_little_suction_slides():
    """Below W / (3 mu) per cup, friction cannot carry the weight: the robot slides."""
    params = wm.load_model_params()
    model = wm.load_scene("wall")
    mass = float(model.body_subtreemass[wm.base_body_id(model)])
    need = mass * GRAVITY / (3.0 * params.contact.friction)
    ids = wm.suction_actuator_ids(model)
    model.actuator_gainprm[ids, 0] = 0.8 * need
    data = _home(model)
    data.ctrl[ids] = 0.0
    data.ctrl[ids[[0, 2, 4]]] = 1.0
    z0 = data.qpos[2]
    for _ in range(int(round(1.0 / model.opt.timestep))):
        mujoco.mj_step(model, data)
    assert z0 - data.qpos[2] > 0.1


def test_suction_reaches_only_a_cup_near_the_surface(models):
    """The adhesion actuator acts through the cup's contacts, which exist only near the
    surface: a cup 1 mm above the floor is pulled, one 10 mm above is not."""
    model = models["floor"]
    data = mujoco.MjData(model)
    a = wm.suction_actuator_ids(model)[0]
    base = wm.base_body_id(model)
    for lift, pulled in ((0.001, True), (0.010, False)):
        wm.reset_to_home(model, data)
        data.qpos[2] += lift
        data.ctrl[:] = 0.0
        data.ctrl[a] = 1.0
        mujoco.mj_forward(model, data)
        # Generalised force of suction along the free joint's z translation.
        qfrc = np.zeros(model.nv)
        moment = np.zeros((model.nu, model.nv))
        mujoco.mju_sparse2dense(
            moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
        )
        qfrc = moment[a] * data.actuator_force[a]
        z_dof = model.jnt_dofadr[model.body_jntadr[base]] + 2
        assert (qfrc[z_dof] < -1.0) == pulled


def test_sensors_report_body_pose_velocity_and_joints(models):
    model = models["wall"]
    data = _home(model)
    rng = np.random.default_rng(11)
    qadr = wm.joint_qpos_adr(model)
    data.qpos[qadr] += rng.uniform(-0.1, 0.1, size=(6, 4))
    data.qvel[:6] = rng.normal(size=6)
    mujoco.mj_forward(model, data)

    def sensor(name: str) -> np.ndarray:
        return np.asarray(data.sensor(name).data)

    np.testing.assert_allclose(sensor("base_pos"), data.qpos[:3], atol=1e-12)
    np.testing.assert_allclose(sensor("base_quat"), data.qpos[3:7], atol=1e-12)
    # Free-joint qvel: world linear velocity, then angular velocity in the body frame.
    rot = data.xmat[wm.base_body_id(model)].reshape(3, 3)
    np.testing.assert_allclose(sensor("base_linvel"), data.qvel[:3], atol=1e-12)
    np.testing.assert_allclose(sensor("base_angvel"), rot @ data.qvel[3:6], atol=1e-12)
    for j in range(1, 7):
        for k in range(1, 5):
            got = sensor(f"leg{j}_q{k}_pos")[0]
            assert got == pytest.approx(data.qpos[qadr[j - 1, k - 1]], abs=1e-12)


_OFFSCREEN_ERROR: list[str] = []  # remembered so a missing backend is probed only once


@pytest.mark.parametrize("scene", SCENES)
def test_tracking_camera_sees_the_robot(models, scene):
    model = models[scene]
    data = _home(model)
    if _OFFSCREEN_ERROR:
        pytest.skip(f"no offscreen OpenGL context (MUJOCO_GL=egl or osmesa): {_OFFSCREEN_ERROR[0]}")
    try:
        renderer = mujoco.Renderer(model, 48, 64)
    except Exception as exc:  # no offscreen GL backend on this machine
        _OFFSCREEN_ERROR.append(str(exc))
        pytest.skip(f"no offscreen OpenGL context (MUJOCO_GL=egl or osmesa): {exc}")
    with renderer:
        renderer.update_scene(data, camera="track")
        renderer.enable_segmentation_rendering()
        seg = renderer.render()
    # Segmentation: (object id, object type) per pixel; count pixels showing robot geoms.
    robot_geoms = {
        i for i in range(model.ngeom) if model.geom_bodyid[i] != 0 and model.geom_group[i] == 2
    }
    is_geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
    robot = np.isin(seg[..., 0], list(robot_geoms)) & is_geom
    assert robot.mean() > 0.02  # the robot fills a visible part of the frame
    # ...and sits near the image centre.
    rows, cols = np.nonzero(robot)
    assert abs(cols.mean() - 32) < 12 and abs(rows.mean() - 24) < 14


def test_plane_pose_maps_through_the_support_site(models):
    for scene, model in models.items():
        assert wm.nominal_height(model) == pytest.approx(HOME_HEIGHT, abs=1e-12)
        home = model.key("home").qpos[:7]
        np.testing.assert_allclose(wm.base_qpos_from_plane_pose(model, 0, 0, 0), home)
        pos, rot = wm.support_frame(model)
        q = wm.base_qpos_from_plane_pose(model, 0.3, -0.2, 0.5)
        data = _home(model)
        data.qpos[:7] = q
        mujoco.mj_kinematics(model, data)
        base = wm.base_body_id(model)
        # Position: plane coordinates (0.3, -0.2) and 0.31 along the support normal.
        np.testing.assert_allclose(rot.T @ (data.xpos[base] - pos), [0.3, -0.2, HOME_HEIGHT])
        # Orientation: body x turned by theta inside the support plane, body z = normal.
        body = data.xmat[base].reshape(3, 3)
        np.testing.assert_allclose(rot.T @ body[:, 0], [np.cos(0.5), np.sin(0.5), 0], atol=1e-12)
        np.testing.assert_allclose(body[:, 2], rot[:, 2], atol=1e-12)
        # The feet then lie on the support surface.
        feet = data.site_xpos[wm.foot_site_ids(model)]
        np.testing.assert_allclose((feet - pos) @ rot[:, 2], 0.0, atol=1e-9, err_msg=scene)


def test_each_scene_starts_in_its_home_pose(models):
    """Opening a scene in the viewer (qpos0) shows the robot in the home pose."""
    for model in models.values():
        np.testing.assert_allclose(model.qpos0, model.key("home").qpos, atol=1e-12)
        np.testing.assert_allclose(model.key("home").ctrl[wm.suction_actuator_ids(model)], 1.0)
        np.testing.assert_allclose(model.key("home").ctrl[wm.position_actuator_ids(model)], 0.0)
