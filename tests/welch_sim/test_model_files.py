"""Generated model files: reproducible byte for byte, and a clean failure on bad input."""

from __future__ import annotations

import tomllib

import pytest

from controllers.params import DEFAULT_PARAMS_PATH, load_params
from welch_sim import model as wm
from welch_sim.model import build


def test_regenerating_reproduces_the_committed_files():
    files = wm.build_model_files(load_params())
    expected = {
        "welch.xml",
        "scene_floor.xml",
        "scene_wall.xml",
        "welch.urdf",
        "README.md",
    }
    rel = {p.relative_to(wm.MODEL_DIR).as_posix() for p in files}
    assert expected <= rel
    assert any(r.startswith("assets/") and r.endswith(".obj") for r in rel)
    for path, text in files.items():
        assert path.is_file(), f"{path} is not committed"
        assert path.read_bytes() == text.encode(), f"{path} differs from a fresh build"


def test_build_is_deterministic_and_follows_the_parameters():
    params = load_params()
    assert wm.build_model_files(params) == wm.build_model_files(params)
    data = tomllib.loads(DEFAULT_PARAMS_PATH.read_text())
    data["geometry"]["l3"] = 0.2
    from controllers.params import params_from_dict

    taller = wm.load_scene("floor", params_from_dict(data))
    assert taller.body("leg1_shank").pos[2] == pytest.approx(-0.2)
    assert taller.key("home").qpos[2] == pytest.approx(0.2 + 0.15)


def _write_bad(tmp_path, mutate) -> str:
    text = DEFAULT_PARAMS_PATH.read_text()
    path = tmp_path / "bad.toml"
    path.write_text(mutate(text))
    return str(path)


@pytest.mark.parametrize(
    ("mutate", "key", "rule"),
    [
        (lambda t: t.replace("l2 = 0.15", ""), "geometry.l2", "missing"),
        (lambda t: t.replace("l1 = 0.09", "l1 = -0.09"), "geometry.l1", "> 0"),
        (lambda t: t.replace("femur = 0.25", "femur = -0.25"), "mass.femur", "> 0"),
        (
            lambda t: t.replace(
                "q3_range = [-0.7853981633974483, 1.3962634015954636]", "q3_range = [0.5, 0.5]"
            ),
            "joints.q3_range",
            "lower < upper",
        ),
    ],
)
def test_builder_cli_rejects_bad_parameters_and_writes_nothing(tmp_path, capsys, mutate, key, rule):
    bad = _write_bad(tmp_path, mutate)
    out = tmp_path / "out"
    status = build.main(["--params", bad, "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 2
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    assert key in lines[0] and rule in lines[0]
    assert not out.exists() or not any(out.iterdir())


def test_builder_cli_writes_every_file(tmp_path, capsys):
    out = tmp_path / "out"
    assert build.main(["--out", str(out)]) == 0
    written = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()}
    expected = {p.relative_to(wm.MODEL_DIR).as_posix() for p in wm.build_model_files()}
    assert written == expected
    assert "wrote" in capsys.readouterr().out


def test_urdf_uses_the_same_meshes_and_masses_as_the_mjcf():
    import xml.etree.ElementTree as ET

    import mujoco
    import yourdfpy

    urdf_path = wm.MODEL_DIR / "welch.urdf"
    urdf = yourdfpy.URDF.load(str(urdf_path), load_meshes=True)
    assert urdf.validate()
    assert sorted(urdf.actuated_joint_names) == sorted(
        f"leg{j}_q{k}" for j in range(1, 7) for k in range(1, 5)
    )
    assert len(urdf.scene.geometry) == 31  # every visual mesh resolved and loaded
    urdf_meshes = {m.get("filename") for m in ET.parse(urdf_path).getroot().iter("mesh")}
    mjcf = ET.parse(wm.MODEL_DIR / "welch_common.xml").getroot()  # included by welch.xml
    meshdir = mjcf.find("compiler").get("meshdir")
    mjcf_meshes = {f"{meshdir}/{m.get('file')}" for m in mjcf.iter("mesh")}
    model = wm.load_scene("floor")
    assert model.nmesh == len(mjcf_meshes)
    assert urdf_meshes == mjcf_meshes
    urdf_mass = sum(link.inertial.mass for link in urdf.robot.links if link.inertial)
    mjcf_mass = model.body_subtreemass[model.body("base").id]
    assert urdf_mass == pytest.approx(mjcf_mass, rel=1e-12)
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "leg6_cup") > 0


def test_urdf_joint_limits_are_the_mjcf_ranges_forces_and_the_servo_speeds():
    """Each URDF joint's range and effort equal the MJCF joint range and actuator force
    range, and its velocity the no-load speed params.toml gives its servo."""
    import mujoco
    import yourdfpy

    urdf = yourdfpy.URDF.load(str(wm.MODEL_DIR / "welch.urdf"), load_meshes=False)
    model = wm.load_scene("floor")
    raw = tomllib.loads(DEFAULT_PARAMS_PATH.read_text())["actuator"]
    for j in range(1, 7):
        for k in range(1, 5):
            name = f"leg{j}_q{k}"
            limit = urdf.joint_map[name].limit
            jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            joint_trn = model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT
            aid = [i for i in range(model.nu) if joint_trn[i] and model.actuator_trnid[i, 0] == jid]
            assert len(aid) == 1
            lo, hi = model.jnt_range[jid]
            assert (limit.lower, limit.upper) == pytest.approx((lo, hi), abs=1e-9)
            assert limit.effort == pytest.approx(model.actuator_forcerange[aid[0], 1], abs=1e-9)
            speed = raw["cup_no_load_speed"] if k == 4 else raw["no_load_speed"]
            assert limit.velocity == pytest.approx(speed, abs=1e-9)
