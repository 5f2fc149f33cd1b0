"""The controllers' parameters: shipped values equal Table 1, bad files fail with one clear line."""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from controllers.exceptions import ParameterError
from controllers.params import DEFAULT_PARAMS_PATH, load_params, params_from_dict

REPO = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def raw() -> dict:
    return tomllib.loads(DEFAULT_PARAMS_PATH.read_text())


CONTROLLER_SECTIONS = ("geometry", "joints")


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
    assert p.source == str(DEFAULT_PARAMS_PATH)


def test_every_missing_key_is_named(raw):
    for section in CONTROLLER_SECTIONS:
        for key in raw[section]:
            data = copy.deepcopy(raw)
            del data[section][key]
            with pytest.raises(ParameterError) as info:
                params_from_dict(data, source="x.toml")
            msg = str(info.value)
            assert "\n" not in msg
            assert f": {section}.{key}: " in msg and "missing" in msg and msg.startswith("x.toml")


@pytest.mark.parametrize("section", CONTROLLER_SECTIONS)
def test_missing_section_is_named(raw, section):
    data = copy.deepcopy(raw)
    del data[section]
    with pytest.raises(ParameterError, match=f": {section}: is missing"):
        params_from_dict(data)


def test_negative_lengths_are_rejected(raw):
    for key, value in raw["geometry"].items():
        if key == "leg1_azimuth":  # an angle, free in sign
            continue
        data = copy.deepcopy(raw)
        data["geometry"][key] = -abs(value) - 0.1
        with pytest.raises(ParameterError) as info:
            params_from_dict(data, source="x.toml")
        msg = str(info.value)
        assert f": geometry.{key}: " in msg and "must be > 0" in msg and "\n" not in msg


@pytest.mark.parametrize("key", ["q1_range", "q2_range", "q3_range", "q4_range"])
@pytest.mark.parametrize("bounds", [(0.3, 0.3), (0.5, -0.5)])
def test_joint_range_with_min_not_below_max_is_rejected(raw, key, bounds):
    data = copy.deepcopy(raw)
    data["joints"][key] = list(bounds)
    with pytest.raises(ParameterError) as info:
        params_from_dict(data, source="x.toml")
    msg = str(info.value)
    assert f": joints.{key}: " in msg and "lower < upper" in msg and "\n" not in msg


def test_wrong_types_and_unknown_keys_are_rejected(raw):
    data = copy.deepcopy(raw)
    data["geometry"]["l1"] = "long"
    with pytest.raises(ParameterError, match="geometry.l1: must be a number"):
        params_from_dict(data)
    data = copy.deepcopy(raw)
    data["joints"]["q5_range"] = [0.0, 1.0]
    with pytest.raises(
        ParameterError,
        match=r"joints.q5_range: unknown key \(did you mean 'q4_range'\?\); allowed: q1_range, "
        r"q2_range",
    ):
        params_from_dict(data)
    data = copy.deepcopy(raw)
    data["colour"] = "red"  # a top-level value, not a table
    with pytest.raises(ParameterError, match=r"colour: must be a table \(\[colour\]\), got 'red'"):
        params_from_dict(data)


def test_unreadable_file_is_reported(tmp_path):
    with pytest.raises(ParameterError, match="cannot be read"):
        load_params(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[geometry\n")
    with pytest.raises(ParameterError, match="invalid TOML"):
        load_params(bad)


def test_the_other_tables_pass_through_unread(raw):
    """The controllers hold their two tables; the model's come through as read, a bad
    value included (welch_sim.model validates those)."""
    data = copy.deepcopy(raw)
    data["contact"]["condim"] = 5  # not a MuJoCo condim: not the controllers' business
    p = params_from_dict(data, source="x.toml")
    assert set(p.model_tables) == set(raw) - set(CONTROLLER_SECTIONS)
    assert p.model_tables["contact"]["condim"] == 5
    assert dict(p.model_tables["cup"]) == raw["cup"]
    data["cup"]["radius"] = 1.0  # a copy: later changes of the caller's dict do not leak
    assert p.model_tables["cup"]["radius"] == raw["cup"]["radius"]
    with pytest.raises(TypeError):
        p.model_tables["cup"]["radius"] = 2.0  # read-only
    fields = {f.name for f in dataclasses.fields(p)}
    assert fields == {*CONTROLLER_SECTIONS, "source", "model_tables"}


def test_the_controllers_import_no_mujoco():
    """Every controllers module imports in a fresh interpreter without MuJoCo."""
    names = sorted(f.stem for f in (REPO / "controllers").glob("*.py") if f.stem != "__init__")
    code = (
        "import importlib, sys\n"
        f"for n in {names!r}:\n"
        "    importlib.import_module('controllers.' + n)\n"
        "print(sorted(m for m in sys.modules if m == 'mujoco' or m.startswith('mujoco.')))\n"
    )
    env = dict(os.environ, PYTHONPATH=str(REPO))
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=REPO, capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
    assert len(names) >= 10  # the modules were found
