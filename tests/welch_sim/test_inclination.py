"""Scenes at any inclination: ``ceiling`` and ``incline:DEG`` (0 = floor, 90 = wall,
180 = ceiling), their validation, their statics and short physics runs on them."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from controllers.geometry import RobotGeometry
from controllers.interface import Action
from welch_sim import loads
from welch_sim import model as wm
from welch_sim.cli import main
from welch_sim.inclination import scene_inclination
from welch_sim.metrics import summarize
from welch_sim.plant import PhysicsPlant
from welch_sim.runner import run_loop
from welch_sim.scenario import load_scenario, with_overrides

GEOM = RobotGeometry.from_params()
G = 9.81


@pytest.mark.parametrize(
    ("name", "deg"),
    [
        ("floor", None),
        ("wall", None),
        ("ceiling", 180.0),
        ("incline:0", 0.0),
        ("incline:45", 45.0),
        ("incline:22.5", 22.5),
        ("incline:180", 180.0),
    ],
)
def test_scene_forms(name, deg):
    assert scene_inclination(name) == deg


BAD = [
    "incline:180.5",
    "incline:-1",
    "incline:",
    "incline:abc",
    "incline:1_0",
    "incline:nan",
    "incline:inf",
    "incline:1e1",
    "ceil",
    "Floor",
    "incline 45",
    "",
]


@pytest.mark.parametrize("name", BAD)
def test_bad_scene_strings_are_refused_naming_file_key_and_forms(scene_refusal, name):
    path, msg = scene_refusal(name)
    for frag in (path, "run.scene", "floor, wall, ceiling, incline:DEG", "[0, 180]"):
        assert frag in msg


@pytest.mark.parametrize("name", ["incline:200", "roof"])
def test_bad_scene_flag_exits_2_and_writes_nothing(tmp_path, capsys, name):
    out = tmp_path / "out"
    assert main(["run", "paper", "--scene", name, "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("welch-sim: --scene: ") and "[0, 180]" in err[0]
    assert not out.exists()


def test_the_wall_and_incline_90_share_gravity_in_the_support_frame():
    """The shipped wall's gravity, expressed in its support frame, is incline:90's; the
    floor's is incline:0's; the ceiling pulls away from the plane (+z) with g."""
    wall = wm.load_scene("wall")
    _, rot = wm.support_frame(wall)
    np.testing.assert_allclose(
        rot.T @ wall.opt.gravity, wm.load_scene("incline:90").opt.gravity, atol=1e-12
    )
    np.testing.assert_array_equal(
        wm.load_scene("incline:0").opt.gravity, wm.load_scene("floor").opt.gravity
    )
    np.testing.assert_allclose(wm.load_scene("ceiling").opt.gravity, (0.0, 0.0, G), atol=1e-12)
    np.testing.assert_allclose(
        wm.load_scene("incline:30").opt.gravity, (0.0, -G / 2, -G * math.sqrt(3) / 2), atol=1e-12
    )


def test_the_generated_scene_is_the_floor_but_for_gravity():
    a, b = wm.load_scene("floor"), wm.load_scene("incline:120")
    assert (a.nbody, a.ngeom, a.nu, a.nq) == (b.nbody, b.ngeom, b.nu, b.nq)
    np.testing.assert_array_equal(a.key_qpos, b.key_qpos)
    np.testing.assert_array_equal(a.site_quat, b.site_quat)


@pytest.mark.parametrize("deg", [0.0, 45.0, 135.0, 180.0])
def test_standing_the_cups_carry_the_normal_part_of_the_weight(deg):
    """Statics: the six tensions T = F_a - N add up to -W cos(deg) (the floor pushes, the
    ceiling pulls); on the ceiling every cup is in tension."""
    plant = PhysicsPlant(GEOM, 0.01, f"incline:{deg:g}", 0.002)
    plant.reset((0.0, 0.0, 0.0), settle=0.5)
    ticks = 60
    mon = loads.LoadMonitor(plant, ticks)
    action = Action(q=np.zeros((6, 4)), suction=np.ones(6))
    for k in range(ticks):
        mon.check(k, plant.apply(k * 0.01, action))
    mon.flush()
    w = float(np.sum(plant.model.body_mass)) * G
    t = mon.rec.tension[-1]
    assert t.sum() == pytest.approx(-w * math.cos(math.radians(deg)), abs=0.03 * w)
    if deg == 180.0:
        assert np.all(t > 0), t
        assert np.all(mon.rec.pull_off_margin[-1] < 1.0)  # every cup pulled, none pressed
    assert mujoco.mj_name2id(plant.model, mujoco.mjtObj.mjOBJ_GEOM, "floor") >= 0


@pytest.fixture(scope="module", params=["incline:0", "incline:45", "incline:90", "ceiling"])
def short_run(request):
    s = with_overrides(load_scenario("paper"), run={"duration": 3.0, "scene": request.param})
    res = run_loop(s)
    return request.param, res, summarize(res)


def test_short_physics_run_holds_without_violations(short_run):
    """3 s of the paper's trajectory (the fast first strides) at 0, 45, 90 and 180 deg:
    no fall, no joint-limit violation, no clamp, no cup lost, every held cup below its
    pull-off force."""
    scene, res, m = short_run
    assert m["scene"] == scene
    assert not res.fell, res.events
    assert m["duration_s"] == pytest.approx(3.0, abs=0.011)
    assert m["joint_limit_violations"] == 0
    assert m["command_clamps"] == 0
    assert m["cup_detachments"] == 0
    assert m["min_pull_off_margin"] > 0.0
    d = res.pose[:, :2] - res.pose_ref[:, :2]
    e = np.hypot(d[:, 0], d[:, 1])
    assert e[-1] < e[0]  # it walks towards the reference


def test_on_the_ceiling_the_stance_tripod_pulls(short_run):
    """On the ceiling the held cups of a single-support tick (three suction commands on)
    together pull the robot towards the plane (sum of T > 0) in every such tick. A single
    cup is not always in tension while walking: the tripod carries the moments of the
    body's accelerations and one cup can be pressed while its partners pull, and during
    the handover both tripods' position servos fight (docs/surfaces.md)."""
    scene, res, _ = short_run
    if scene != "ceiling":
        pytest.skip("ceiling only")
    t = res.loads.rec.tension
    held = np.isfinite(t)
    assert held.sum() > 0.4 * t.size  # a tripod: three cups held about half the time
    single = (res.suction.sum(axis=1) == 3) & held.any(axis=1)
    assert single.sum() > 0.3 * len(t)
    total = np.where(held, t, 0.0).sum(axis=1)
    assert np.all(total[single] > 0.0), total[single].min()


_TRIPOD_CEILING = (
    "known limit (docs/surfaces.md): on the ceiling a tripod that loses a cup hangs from two "
    "cups, the weight has a moment about their line; the body sags away from the plane and tips. "
    "Strict: a fix shows here"
)


@pytest.mark.parametrize(
    ("scenario", "leg"),
    [
        pytest.param("paper", 1, marks=pytest.mark.xfail(strict=True, reason=_TRIPOD_CEILING)),
        pytest.param("paper", 4, marks=pytest.mark.xfail(strict=True, reason=_TRIPOD_CEILING)),
        ("paper_wave", 1),
        ("paper_wave", 4),
    ],
)
def test_cup_failure_on_the_ceiling_the_other_stance_cups_hold(scenario, leg):
    """One cup loses its suction for a whole stance phase on the ceiling: with the wave
    gait (five cups hold, four then) the others carry the weight; the tripod's two
    partners do not (for any leg; docs/surfaces.md)."""
    s = with_overrides(
        load_scenario(scenario),
        run={"duration": 6.0, "settle_time": 0.0, "scene": "ceiling", "video": False},
        initial={"pose": (0.0, 1.5, 0.0)},  # on the reference (Eq. 21 at t = 0)
        disturbance={"cup_failure": {"t": 2.0, "leg": leg}},
    )
    r = run_loop(s)
    m = summarize(r)
    assert any("suction lost" in w for _, w in r.events)
    assert any("suction back" in w for _, w in r.events), r.events  # the stance passed
    assert not m["fell"], r.events
    assert m["joint_limit_violations"] == 0
    assert m["max_position_error_m"] < 0.05
