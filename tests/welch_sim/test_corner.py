"""The corner scene: the floor meeting a glass wall at an inside 90-degree edge
(``corner`` / ``corner:DIST``), its support planes, its contacts and its validation."""

from __future__ import annotations

import csv

import mujoco
import numpy as np
import pytest

from welch_sim import loads
from welch_sim import model as wm
from welch_sim.cli import main
from welch_sim.inclination import CORNER_DISTANCE, CORNER_RANGE, corner_distance, corner_start
from welch_sim.model.generated import CORNER_WALL_HOME_Y
from welch_sim.model.scene import support_planes


def _geom(model, name: str) -> int:
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)
    assert gid >= 0, name
    return gid


@pytest.mark.parametrize(
    ("name", "dist"),
    [("corner", CORNER_DISTANCE), ("corner:2.5", 2.5), ("corner:0.5", 0.5), ("corner:100", 100.0)],
)
def test_corner_forms(name, dist):
    assert corner_distance(name) == dist


@pytest.mark.parametrize(
    "name", ["corner:0.49", "corner:100.5", "corner:", "corner:abc", "corner:1e1", "corner:-1"]
)
def test_bad_corner_distance_is_refused_naming_file_key_and_range(scene_refusal, name):
    path, msg = scene_refusal(name)
    for frag in (path, "run.scene", "corner:DIST", "[0.5, 100] m"):
        assert frag in msg


def test_bad_corner_flag_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "paper", "--scene", "corner:0.1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("welch-sim: --scene: ") and "[0.5, 100] m" in err[0]
    assert not out.exists()


@pytest.mark.parametrize("dist", [CORNER_DISTANCE, 3.0])
def test_support_planes_of_the_corner_are_the_floor_and_the_wall_face(dist):
    """Closed form: the floor z = 0 (normal +z) and the wall x = DIST (normal -x towards
    the robot), the wall's frame x along the wall (-y), y up, origin on the edge."""
    m = wm.load_scene(f"corner:{dist:g}")
    planes = support_planes(m)
    assert list(planes) == ["floor", "wall"]
    floor, wall = planes["floor"], planes["wall"]
    assert floor.site == "support" and wall.site == "support_wall"
    np.testing.assert_allclose(floor.origin, 0.0, atol=1e-12)
    np.testing.assert_allclose(floor.rotation, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(wall.origin, (dist, 0.0, 0.0), atol=1e-12)
    np.testing.assert_allclose(wall.normal, (-1.0, 0.0, 0.0), atol=1e-12)
    # A foothold 0.2 m along the wall and 0.5 m up is at world y = -0.2, z = 0.5.
    np.testing.assert_allclose(wall.to_world((0.2, 0.5)), (dist, -0.2, 0.5), atol=1e-12)
    np.testing.assert_allclose(wall.to_plane((dist - 0.1, 0.3, 0.7)), (-0.3, 0.7, 0.1), atol=1e-12)
    # The start frame is the floor's (the plant's support frame).
    pos, rot = wm.support_frame(m)
    np.testing.assert_array_equal(pos, floor.origin)
    np.testing.assert_array_equal(rot, floor.rotation)
    # The wall geom's plane is the support plane: its normal, and the site lies on it.
    g = _geom(m, "wall")
    gmat = np.zeros(9)
    mujoco.mju_quat2Mat(gmat, m.geom_quat[g])
    np.testing.assert_allclose(gmat.reshape(3, 3)[:, 2], (-1.0, 0.0, 0.0), atol=1e-12)
    assert m.geom_pos[g][0] == pytest.approx(dist)


def test_single_plane_scenes_have_one_support_plane():
    assert list(support_planes(wm.load_scene("floor"))) == ["floor"]
    wall = support_planes(wm.load_scene("wall"))["wall"]
    np.testing.assert_allclose(wall.normal, (0.0, -1.0, 0.0), atol=1e-12)


def test_corner_is_the_floor_scene_plus_the_wall():
    """Same robot, home keyframe and floor; the wall geom has the shipped wall's contact
    parameters (defaults; the cups' class has priority)."""
    floor, corner, shipped = wm.load_scene("floor"), wm.load_scene("corner"), wm.load_scene("wall")
    assert (floor.nbody, floor.nu, floor.nq) == (corner.nbody, corner.nu, corner.nq)
    np.testing.assert_array_equal(floor.key_qpos, corner.key_qpos)
    np.testing.assert_array_equal(floor.opt.gravity, corner.opt.gravity)
    a, b = _geom(corner, "wall"), _geom(shipped, "wall")
    for attr in (
        "geom_friction",
        "geom_solref",
        "geom_solimp",
        "geom_margin",
        "geom_gap",
        "geom_contype",
        "geom_conaffinity",
        "geom_condim",
        "geom_priority",
    ):
        np.testing.assert_array_equal(getattr(corner, attr)[a], getattr(shipped, attr)[b], attr)
    assert corner.geom_type[a] == mujoco.mjtGeom.mjGEOM_PLANE


def test_home_pose_is_clear_of_the_wall_at_the_smallest_distance():
    """At DIST = 0.5 m (the range's lower bound) no robot geom reaches the wall at home:
    MuJoCo's signed distance of every robot collision geom to the wall plane is > 0."""
    m = wm.load_scene(f"corner:{CORNER_RANGE[0]:g}")
    loads.set_link_collisions(m, True)
    d = mujoco.MjData(m)
    wm.reset_to_home(m, d)
    wall = _geom(m, "wall")
    robot = [g for g in range(m.ngeom) if m.geom_bodyid[g] > 0 and m.geom_contype[g]]
    assert len(robot) > 6
    fromto = np.zeros(6)
    for g in robot:
        assert mujoco.mj_geomDistance(m, d, wall, g, 1.0, fromto) > 0.0, m.geom(g).name
    assert not any(wall in (c.geom1, c.geom2) for c in d.contact[: d.ncon])


def _contacts_with(m, d, geom: int) -> list:
    return [c for c in d.contact[: d.ncon] if geom in (c.geom1, c.geom2)]


@pytest.mark.parametrize("depth", [0.001, 0.003])
def test_cups_pressed_against_the_wall_touch_the_wall_geom(depth):
    """The robot posed on the wall plane (body axes = the wall frame, joints 0), its hip
    plane ``depth`` closer than L3 + L4: every cup face is ``depth`` into the glass, so
    each cup touches the geom ``wall`` (nothing else) with the wall's normal and a
    penetration of ``depth``."""
    m = wm.load_scene("corner")
    d = mujoco.MjData(m)
    wall = support_planes(m)["wall"]
    h = wm.nominal_height(m)
    d.qpos[:] = m.qpos0
    adr = wm.root_qpos_adr(m)
    d.qpos[adr : adr + 3] = wall.to_world((0.0, 1.0), h - depth)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, wall.rotation.ravel())
    d.qpos[adr + 3 : adr + 7] = quat
    mujoco.mj_forward(m, d)
    wall_geom, floor_geom = _geom(m, "wall"), _geom(m, "floor")
    assert not _contacts_with(m, d, floor_geom)
    for j in range(1, 7):
        cup = _geom(m, f"leg{j}_cup_collision")
        cs = [c for c in d.contact[: d.ncon] if cup in (c.geom1, c.geom2)]
        assert cs, f"leg {j}"
        assert all(wall_geom in (c.geom1, c.geom2) for c in cs)
        assert min(c.dist for c in cs) == pytest.approx(-depth, abs=2e-5)
        for c in cs:
            assert abs(c.frame[:3] @ wall.normal) == pytest.approx(1.0, abs=1e-9)
    # Nothing but the cups touches: the links are `depth` + the cup's height clear.
    assert len(_contacts_with(m, d, wall_geom)) == sum(
        1
        for c in d.contact[: d.ncon]
        if m.geom_bodyid[c.geom2] in wm.cup_body_ids(m)
        or m.geom_bodyid[c.geom1] in wm.cup_body_ids(m)
    )


def test_link_capsules_hit_the_wall_only_when_link_collisions_are_on():
    """The robot standing on the floor with the wall through leg 1's tibia (world x of
    the tibia axis = base x + L1 + L2): with link collisions on the tibia capsule touches
    the wall; off, the links are not collision geoms and only the cup does."""
    m = wm.load_scene("corner")
    d = mujoco.MjData(m)
    wall_geom = _geom(m, "wall")
    tibia = _geom(m, "leg1_tibia_collision")
    wm.reset_to_home(m, d)
    tibia_x = d.geom_xpos[tibia][0]
    adr = wm.root_qpos_adr(m)
    for on in (True, False):
        loads.set_link_collisions(m, on)
        wm.reset_to_home(m, d)
        d.qpos[adr] = CORNER_DISTANCE - tibia_x  # the wall plane through the tibia's axis
        mujoco.mj_forward(m, d)
        hit = {
            m.geom(c.geom1 if c.geom2 == wall_geom else c.geom2).name
            for c in _contacts_with(m, d, wall_geom)
        }
        assert "leg1_cup_collision" in hit
        assert ("leg1_tibia_collision" in hit) == on, hit


def _rows(path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    drop = rows[0].index("mpc_ms")
    return [[v for i, v in enumerate(r) if i != drop] for r in rows]


def test_cli_corner_far_away_equals_the_floor(tmp_path):
    """``--scene corner:20`` from the CLI: the paper's first 1.5 s equal the floor's bit for
    bit (the wall is beyond reach; it adds no contact), and the summary names the scene."""
    import json

    outs = {}
    for scene in ("floor", "corner:20"):
        out = tmp_path / scene.replace(":", "_")
        args = ["run", "paper", "--scene", scene, "--duration", "1.5", "--out", str(out)]
        assert main([*args, "--no-video", "--no-plots", "--quiet"]) == 0
        outs[scene] = out
    assert json.loads((outs["corner:20"] / "summary.json").read_text())["scene"] == "corner:20"
    a, b = _rows(outs["floor"] / "timeseries.csv"), _rows(outs["corner:20"] / "timeseries.csv")
    assert len(a) > 100
    assert a == b


# ---- the corner with the robot's start on the wall -----------------------------------


@pytest.mark.parametrize(
    ("name", "dist", "start"),
    [
        ("corner", CORNER_DISTANCE, "floor"),
        ("corner:2.5", 2.5, "floor"),
        ("corner_wall", CORNER_DISTANCE, "wall"),
        ("corner_wall:2.5", 2.5, "wall"),
        ("floor", None, None),
        ("corner_wall:0.1", None, None),
    ],
)
def test_corner_start_forms(name, dist, start):
    assert corner_distance(name) == dist
    assert corner_start(name) == start


@pytest.mark.parametrize("name", ["corner_wall:0.49", "corner_wall:", "corner_wall:x"])
def test_bad_corner_wall_distance_is_refused(scene_refusal, name):
    path, msg = scene_refusal(name)
    for frag in (path, "run.scene", "corner_wall:DIST", "[0.5, 100] m"):
        assert frag in msg


def test_corner_wall_starts_the_robot_on_the_wall_of_the_same_corner():
    """The same planes as ``corner`` (origins, axes), the start site on the wall; the home
    keyframe puts the base at the wall's plane pose (0, CORNER_WALL_HOME_Y, 0) at the
    nominal height L3 + L4 (body axes = the wall's frame), where every cup touches the
    glass and nothing touches the floor."""
    m, ref = wm.load_scene("corner_wall:2"), wm.load_scene("corner:2")
    planes, ref_planes = support_planes(m), support_planes(ref)
    assert list(planes) == ["wall", "floor"]
    assert planes["wall"].site == "support" and planes["floor"].site == "support_floor"
    for name in ("wall", "floor"):
        np.testing.assert_allclose(planes[name].origin, ref_planes[name].origin, atol=1e-12)
        np.testing.assert_allclose(planes[name].rotation, ref_planes[name].rotation, atol=1e-12)
    pos, rot = wm.support_frame(m)
    np.testing.assert_allclose(pos, [2.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rot, planes["wall"].rotation, atol=1e-12)
    d = mujoco.MjData(m)
    wm.reset_to_home(m, d)
    b = wm.base_body_id(m)
    h = wm.nominal_height(m)
    # Base at (0, y, h) of the wall's frame: world (2 - h, 0, y).
    np.testing.assert_allclose(d.xpos[b], [2.0 - h, 0.0, CORNER_WALL_HOME_Y], atol=1e-9)
    np.testing.assert_allclose(d.xmat[b].reshape(3, 3), rot, atol=1e-9)
    wall_geom, floor_geom = _geom(m, "wall"), _geom(m, "floor")
    assert not _contacts_with(m, d, floor_geom)
    touching = {
        m.geom(c.geom1 if c.geom2 == wall_geom else c.geom2).name
        for c in _contacts_with(m, d, wall_geom)
    }
    assert touching == {f"leg{j}_cup_collision" for j in range(1, 7)}
