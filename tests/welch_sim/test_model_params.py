"""The model's parameters (masses, servos, cups, MuJoCo's contact and solver settings):
validated on the model side with one-line messages, and what reaches the compiled model."""

from __future__ import annotations

import copy
import tomllib

import mujoco
import pytest

from controllers.exceptions import ParameterError
from controllers.params import DEFAULT_PARAMS_PATH, params_from_dict
from welch_sim.model import load_model_params, load_scene, model_params

MODEL_SECTIONS = ("mass", "actuator", "cup", "contact", "sim")


@pytest.fixture(scope="module")
def raw() -> dict:
    return tomllib.loads(DEFAULT_PARAMS_PATH.read_text())


def _model(data: dict, source: str = "x.toml"):
    return model_params(params_from_dict(data, source=source))


def test_shipped_model_parameters():
    p = load_model_params()
    assert p.mass.total == pytest.approx(7.8)  # the model README's figure
    assert (p.contact.condim, p.sim.cone, p.contact.timeconst) == (3, "pyramidal", 0.01)
    assert p.source == str(DEFAULT_PARAMS_PATH)
    assert p.geometry.l2 == 0.15 and p.joints.q1_range[1] > 0  # the controllers' tables too
    assert model_params(p) is p


def test_every_missing_key_is_named(raw):
    for section in MODEL_SECTIONS:
        for key in raw[section]:
            data = copy.deepcopy(raw)
            del data[section][key]
            params_from_dict(data, source="x.toml")  # not the controllers' tables
            with pytest.raises(ParameterError) as info:
                _model(data)
            msg = str(info.value)
            assert "\n" not in msg
            assert f": {section}.{key}: " in msg and "missing" in msg and msg.startswith("x.toml")


@pytest.mark.parametrize("section", MODEL_SECTIONS)
def test_missing_section_is_named(raw, section):
    data = copy.deepcopy(raw)
    del data[section]
    with pytest.raises(ParameterError, match=f"x.toml: {section}: is missing"):
        _model(data)


def test_negative_masses_are_rejected(raw):
    for key, value in raw["mass"].items():
        data = copy.deepcopy(raw)
        data["mass"][key] = -abs(value) - 0.1
        with pytest.raises(ParameterError) as info:
            _model(data)
        msg = str(info.value)
        assert f": mass.{key}: " in msg and "must be > 0" in msg and "\n" not in msg


def test_wrong_types_and_unknown_keys_and_sections_are_rejected(raw):
    data = copy.deepcopy(raw)
    data["cup"]["radius"] = "big"
    with pytest.raises(ParameterError, match="cup.radius: must be a number"):
        _model(data)
    data = copy.deepcopy(raw)
    data["sim"]["noslip_iterations"] = 2.5
    with pytest.raises(ParameterError, match="sim.noslip_iterations: must be an integer"):
        _model(data)
    data = copy.deepcopy(raw)
    data["cup"]["colour"] = 1.0
    with pytest.raises(
        ParameterError, match=r"cup.colour: unknown key( \(did you mean '\w+'\?\))?; allowed: "
    ):
        _model(data)
    data = copy.deepcopy(raw)
    data["lights"] = {"n": 2}
    with pytest.raises(
        ParameterError,
        match=r"x.toml: lights: unknown key( \(did you mean '\w+'\?\))?; allowed: "
        r"geometry, joints, ",
    ):
        _model(data)


@pytest.mark.parametrize(
    ("section", "key", "value", "rule"),
    [
        ("contact", "condim", 2, "must be one of 1, 3, 4, 6, got 2"),
        ("contact", "condim", 5, "must be one of 1, 3, 4, 6, got 5"),
        ("contact", "condim", 0, "must be > 0, got 0"),
        ("contact", "condim", 3.0, "must be an integer, got 3.0"),
        ("contact", "timeconst", 0.0, "must be > 0, got 0.0"),
        ("sim", "cone", "conical", "must be one of 'pyramidal', 'elliptic', got 'conical'"),
        ("sim", "cone", 1, "must be one of 'pyramidal', 'elliptic', got 1"),
        ("sim", "cone", "", "must be one of 'pyramidal', 'elliptic', got ''"),
    ],
)
def test_values_outside_mujocos_choices_are_rejected(raw, section, key, value, rule):
    bad = copy.deepcopy(raw)
    bad[section][key] = value
    with pytest.raises(ParameterError) as exc:
        _model(bad, source="p.toml")
    assert str(exc.value) == f"p.toml: {section}.{key}: {rule}"


def test_a_bad_model_value_stops_the_model_build(raw):
    bad = copy.deepcopy(raw)
    bad["contact"]["condim"] = 5
    with pytest.raises(ParameterError, match="contact.condim: "):
        load_scene("floor", params=params_from_dict(bad, source="p.toml"))


def test_contact_condim_and_time_constant_reach_the_cup_geoms(raw):
    for condim, timeconst in ((3, 0.01), (6, 0.02)):
        changed = copy.deepcopy(raw)
        changed["contact"]["condim"] = condim
        changed["contact"]["timeconst"] = timeconst
        m = load_scene("floor", params=params_from_dict(changed, source="p.toml"))
        cups = [m.geom(f"leg{j}_cup_collision").id for j in range(1, 7)]
        assert set(m.geom_condim[cups].tolist()) == {condim}
        assert {tuple(m.geom_solref[c].tolist()) for c in cups} == {(timeconst, 1.0)}
        assert m.geom_condim[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")] == 3


def test_friction_cone_reaches_the_model(raw):
    for name, value in (
        ("pyramidal", mujoco.mjtCone.mjCONE_PYRAMIDAL),
        ("elliptic", mujoco.mjtCone.mjCONE_ELLIPTIC),
    ):
        changed = copy.deepcopy(raw)
        changed["sim"]["cone"] = name
        m = load_scene("wall", params=params_from_dict(changed, source="p.toml"))
        assert m.opt.cone == value
