"""The parameter source: shipped values equal Table 1, bad files fail with one clear line."""

from __future__ import annotations

import copy
import math
import tomllib

import pytest

from controllers.exceptions import ParameterError
from controllers.params import DEFAULT_PARAMS_PATH, load_params, params_from_dict


@pytest.fixture(scope="module")
def raw() -> dict:
    return tomllib.loads(DEFAULT_PARAMS_PATH.read_text())


def _keys(raw: dict) -> list[tuple[str, str]]:
    return [(s, k) for s, table in raw.items() for k in table]


def test_shipped_parameters_are_table_1():
    p = load_params()
    g, j = p.geometry, p.joints
    assert (g.body_radius, g.l1, g.l2, g.l3, g.l4) == (0.18, 0.09, 0.15, 0.16, 0.15)
    expected = [
        (-math.pi / 3, math.pi / 3),
        (-math.pi / 2, math.pi / 2),
        (-math.pi / 4, 4 * math.pi / 9),
        (-math.pi / 2, math.pi / 2),
    ]
    for got, want in zip(j.ranges, expected, strict=True):
        assert got == pytest.approx(want, abs=1e-15)
    assert p.mass.total == pytest.approx(7.8)
    assert p.source == str(DEFAULT_PARAMS_PATH)


def test_every_missing_key_is_named(raw):
    for section, key in _keys(raw):
        data = copy.deepcopy(raw)
        del data[section][key]
        with pytest.raises(ParameterError) as info:
            params_from_dict(data, source="x.toml")
        msg = str(info.value)
        assert "\n" not in msg
        assert f"'{section}.{key}'" in msg and "missing" in msg and msg.startswith("x.toml")


def test_missing_section_is_named(raw):
    data = copy.deepcopy(raw)
    del data["cup"]
    with pytest.raises(ParameterError, match="'cup' is missing"):
        params_from_dict(data)


@pytest.mark.parametrize("section", ["geometry", "mass"])
def test_negative_lengths_and_masses_are_rejected(raw, section):
    for key, value in raw[section].items():
        if key == "leg1_azimuth":  # an angle, free in sign
            continue
        data = copy.deepcopy(raw)
        data[section][key] = -abs(value) - 0.1
        with pytest.raises(ParameterError) as info:
            params_from_dict(data, source="x.toml")
        msg = str(info.value)
        assert f"'{section}.{key}'" in msg and "must be > 0" in msg and "\n" not in msg


@pytest.mark.parametrize("key", ["q1_range", "q2_range", "q3_range", "q4_range"])
@pytest.mark.parametrize("bounds", [(0.3, 0.3), (0.5, -0.5)])
def test_joint_range_with_min_not_below_max_is_rejected(raw, key, bounds):
    data = copy.deepcopy(raw)
    data["joints"][key] = list(bounds)
    with pytest.raises(ParameterError) as info:
        params_from_dict(data, source="x.toml")
    msg = str(info.value)
    assert f"'joints.{key}'" in msg and "lower < upper" in msg and "\n" not in msg


def test_wrong_types_and_unknown_keys_are_rejected(raw):
    data = copy.deepcopy(raw)
    data["cup"]["radius"] = "big"
    with pytest.raises(ParameterError, match="'cup.radius' must be a number"):
        params_from_dict(data)
    data = copy.deepcopy(raw)
    data["sim"]["noslip_iterations"] = 2.5
    with pytest.raises(ParameterError, match="'sim.noslip_iterations' must be an integer"):
        params_from_dict(data)
    data = copy.deepcopy(raw)
    data["cup"]["colour"] = 1.0
    with pytest.raises(ParameterError, match="'cup.colour' is not a known key"):
        params_from_dict(data)


def test_unreadable_file_is_reported(tmp_path):
    with pytest.raises(ParameterError, match="cannot be read"):
        load_params(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry\n")
    with pytest.raises(ParameterError, match="invalid TOML"):
        load_params(bad)


@pytest.mark.parametrize(
    ("section", "key", "value", "rule"),
    [
        ("contact", "condim", 2, "must be one of 1, 3, 4, 6, got 2"),
        ("contact", "condim", 5, "must be one of 1, 3, 4, 6, got 5"),
        ("contact", "condim", 0, "must be > 0, got 0"),
        ("contact", "condim", 3.0, "must be an integer, got 3.0"),
        ("sim", "cone", "conical", "must be one of 'pyramidal', 'elliptic', got 'conical'"),
        ("sim", "cone", 1, "must be one of 'pyramidal', 'elliptic', got 1"),
        ("sim", "cone", "", "must be one of 'pyramidal', 'elliptic', got ''"),
    ],
)
def test_values_outside_mujocos_choices_are_rejected(raw, section, key, value, rule):
    bad = copy.deepcopy(raw)
    bad[section][key] = value
    with pytest.raises(ParameterError) as exc:
        params_from_dict(bad, source="p.toml")
    assert str(exc.value) == f"p.toml: key '{section}.{key}' {rule}"


def test_contact_condim_reaches_the_cup_geoms(raw):
    import mujoco

    from welch_sim.model import load_scene

    for condim in (3, 6):
        changed = copy.deepcopy(raw)
        changed["contact"]["condim"] = condim
        m = load_scene("floor", params=params_from_dict(changed, source="p.toml"))
        cups = [m.geom(f"leg{j}_cup_collision").id for j in range(1, 7)]
        assert set(m.geom_condim[cups].tolist()) == {condim}
        assert m.geom_condim[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")] == 3


def test_friction_cone_reaches_the_model(raw):
    import mujoco

    from welch_sim.model import load_scene

    for name, value in (
        ("pyramidal", mujoco.mjtCone.mjCONE_PYRAMIDAL),
        ("elliptic", mujoco.mjtCone.mjCONE_ELLIPTIC),
    ):
        changed = copy.deepcopy(raw)
        changed["sim"]["cone"] = name
        m = load_scene("wall", params=params_from_dict(changed, source="p.toml"))
        assert m.opt.cone == value
