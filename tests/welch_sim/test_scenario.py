"""Scenario files: defaults, shipped files, and one-line errors for bad input."""

from __future__ import annotations

import pytest

from welch_sim.exceptions import ScenarioError
from welch_sim.scenario import (
    PluginSpec,
    load_scenario,
    scenario_from_dict,
    shipped_scenarios,
    with_overrides,
)


def _write(tmp_path, text: str, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_every_shipped_scenario_loads():
    shipped = shipped_scenarios()
    required = {
        "paper",
        "paper_kinematic",
        "paper_unconstrained",
        "paper_common_reference",
        "wall_climb",
    }
    assert required <= set(shipped)
    assert len(shipped) >= len(required) + 2
    for name in shipped:
        s = load_scenario(name)
        assert s.name == name
        assert s.description


def test_paper_scenario_matches_the_paper_setup():
    s = load_scenario("paper")
    assert s.initial.pose == (0.0, -1.0, 0.0)
    mpc = s.controller.mpc
    assert (mpc.n_p, mpc.n_c, mpc.ts) == (30, 2, 0.01)
    assert mpc.q_weight == (10.0,) * 3 and mpc.r_weight == (500.0,) * 3
    assert s.run.mode == "physics" and s.run.scene == "floor"
    assert mpc.limb_constraints and s.controller.reference_stride == "replanned"


@pytest.mark.parametrize(
    "text, fragments",
    [
        ("[run]\nmode = 'physic'\n", ["run.mode", "kinematic, physics"]),
        ("[run]\nduraton = 3\n", ["run.duraton", "did you mean 'duration'"]),
        ("[controler]\n", ["controler", "did you mean 'controller'"]),
        ("[run]\nduration = 'long'\n", ["run.duration", "number"]),
        ("[run]\nduration = -1.0\n", ["run.duration", "> 0"]),
        ("[controller]\nn_p = 0\n", ["controller.n_p", "[1, 1000]"]),
        ("[controller]\nn_c = 0\n", ["controller.n_c", "[1, 100]"]),
        ("[controller]\nn_p = 3\nn_c = 4\n", ["controller.n_c", "<= controller.n_p"]),
        ("[controller]\nts = 0.0\n", ["controller.ts", "> 0"]),
        ("[controller]\nts = 0.001\n", [": physics.timestep: must be <= controller.ts"]),
        # 3.33 physics steps per 10 ms tick: the physics would run 9 ms of every 10.
        ("[physics]\ntimestep = 0.003\n", [": physics.timestep: must divide controller.ts"]),
        ("[controller]\nts = 0.015\n", ["physics.timestep", "whole steps", "0.002"]),
        ("[controller]\nq_weight = [10.0, 0.0, 10.0]\n", ["controller.q_weight", "[1e-06, 1e+06]"]),
        ("[controller]\nr_weight = [500.0, -1.0, 500.0]\n", ["controller.r_weight", "[0, 1e+06]"]),
        ("[initial]\npose = [0.0, 1.0]\n", ["initial.pose", "3 numbers"]),
        ("[initial]\npose = [0.0, nan, 0.0]\n", ["initial.pose", "finite"]),
        ("[initial]\npose = [0.0, inf, 0.0]\n", ["initial.pose", "finite"]),
        ("[run]\nmode = \n", ["invalid TOML", "line 2"]),
    ],
)
def test_bad_scenario_is_one_line_naming_file_and_key(tmp_path, text, fragments):
    p = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(p))
    msg = str(err.value)
    assert "\n" not in msg
    assert str(p) in msg
    for frag in fragments:
        assert frag in msg


def test_a_scenario_file_that_is_not_utf8_is_one_line_naming_it(tmp_path):
    p = tmp_path / "latin1.toml"
    p.write_bytes('description = "café"\n'.encode("latin-1"))
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(p))
    assert str(err.value) == f"{p}: is not UTF-8 text (byte 0xe9 at offset 18); save it as UTF-8"


def test_a_scenario_file_with_a_byte_order_mark_is_read(tmp_path):
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + b'description = "x"\n[run]\nduration = 2.0\n')
    s = load_scenario(str(p))
    assert (s.description, s.run.duration) == ("x", 2.0)


@pytest.mark.parametrize(
    "data",
    [
        {"controller": {"n_p": 1000, "n_c": 100}},
        {"controller": {"ts": 0.1}, "physics": {"timestep": 0.01}},
        {"controller": {"ts": 0.001}, "physics": {"timestep": 1e-5}},
        {"physics": {"settle": 10.0}},
        {"controller": {"q_weight": [1e6, 1e-6, 1.0], "r_weight": [1e6, 0.0, 1.0]}},
        {"run": {"max_fallback_share": 0.0}},
        {"run": {"max_fallback_share": 1.0}},
    ],
)
def test_values_on_the_ends_of_their_ranges_are_accepted(data):
    s = scenario_from_dict(data)
    for table, values in data.items():
        for k, v in values.items():
            obj = s.controller.mpc if table == "controller" else getattr(s, table)
            got = getattr(obj, k)
            assert (list(got) if isinstance(got, tuple) else got) == v


def test_one_physics_step_per_control_tick_is_allowed():
    s = scenario_from_dict({"physics": {"timestep": 0.01}, "controller": {"ts": 0.01}})
    assert s.physics.timestep == s.controller.ts == 0.01


def test_unknown_scenario_name_lists_shipped_ones():
    with pytest.raises(ScenarioError) as err:
        load_scenario("papr")
    msg = str(err.value)
    assert "unknown scenario" in msg and "did you mean 'paper'" in msg


def test_defaults_are_the_paper_controller():
    s = scenario_from_dict({"reference": {"type": "paper"}})
    assert (s.controller.mpc.n_p, s.controller.mpc.n_c) == (30, 2)


# The documented contract of a refused scenario: exactly "<file>: <key>: <message>".
_NO_TYPE = 'is missing (e.g. type = "paper")'


@pytest.mark.parametrize(
    "data, key, message",
    [
        (
            {"run": {"mode": "physic"}},
            "run.mode",
            "must be one of kinematic, physics, got 'physic' (did you mean 'physics'?)",
        ),
        ({"run": {"duration": -1.0}}, "run.duration", "must be > 0, got -1.0"),
        (
            {"controller": {"qp_solver": "cvxopt"}},
            "controller.qp_solver",
            "must be one of osqp, daqp, quadprog, got 'cvxopt'",
        ),
        ({"controller": {"ts": 0.0}}, "controller.ts", "must be > 0, got 0.0"),
        (
            {"physics": {"odometry_fit": "robust"}},
            "physics.odometry_fit",
            "must be one of equal, vacuum, got 'robust'",
        ),
        (
            {"controller": {"servo_governor": "sideways"}},
            "controller.servo_governor",
            "must be one of uniform, turn_first, got 'sideways'",
        ),
        (
            {"controller": {"servo_lead": [0.001, 0.001]}},
            "controller.servo_lead",
            "must be a list of 4 numbers, got [0.001, 0.001]",
        ),
        (
            {"controller": {"servo_lead": [0.2, 0.0, 0.0, 0.0]}},
            "controller.servo_lead",
            "must be in [0, 0.1] s, got [0.2, 0.0, 0.0, 0.0]",
        ),
        ({"physics": {"settle": -0.5}}, "physics.settle", "must be >= 0, got -0.5"),
        ({"run": {"seed": -1}}, "run.seed", "must be >= 0, got -1"),
        ({"controller": {"n_p": 0}}, "controller.n_p", "must be in [1, 1000] steps, got 0"),
        (
            {"controller": {"n_p": 1, "n_c": 0}},
            "controller.n_c",
            "must be in [1, 100] steps, got 0",
        ),
        (
            {"controller": {"n_p": 3, "n_c": 4}},
            "controller.n_c",
            "must be <= controller.n_p = 3, got 4",
        ),
        (
            {"controller": {"n_c": 31}},  # the default n_p is 30
            "controller.n_c",
            "must be <= controller.n_p = 30, got 31",
        ),
        (
            {"controller": {"q_weight": [10.0, 0.0, 10.0]}},
            "controller.q_weight",
            "must be in [1e-06, 1e+06], got [10.0, 0.0, 10.0]",
        ),
        (
            {"controller": {"r_weight": [500.0, -1e-9, 500.0]}},
            "controller.r_weight",
            "must be in [0, 1e+06], got [500.0, -1e-09, 500.0]",
        ),
        # Values that used to reach the simulation and end in a traceback or a hang.
        (
            {"controller": {"n_p": 10**9}},
            "controller.n_p",
            "must be in [1, 1000] steps, got 1000000000",
        ),
        ({"controller": {"n_p": 1001}}, "controller.n_p", "must be in [1, 1000] steps, got 1001"),
        (
            {"controller": {"ts": 1e-7}, "physics": {"timestep": 1e-7}},
            "physics.timestep",
            "must be in [1e-05, 0.01] s, got 1e-07",
        ),
        ({"controller": {"ts": 1e-7}}, "controller.ts", "must be in [0.001, 0.1] s, got 1e-07"),
        ({"physics": {"settle": 1e9}}, "physics.settle", "must be in [0, 10] s, got 1000000000.0"),
        (
            {"controller": {"q_weight": [1e300, 10.0, 10.0]}},
            "controller.q_weight",
            "must be in [1e-06, 1e+06], got [1e+300, 10.0, 10.0]",
        ),
        (
            {"run": {"max_fallback_share": 1.5}},
            "run.max_fallback_share",
            "must be in [0, 1], got 1.5",
        ),
        ({"video": {"width": 10**6}}, "video.width", "must be in [16, 8192] px, got 1000000"),
        ({"reference": {}}, "reference.type", _NO_TYPE),
        ({"reference": {"speed": 0.1}}, "reference.type", _NO_TYPE),
        ({"reference": "paper"}, "reference.type", _NO_TYPE),
        ({"reference": ["type"]}, "reference.type", _NO_TYPE),
        (
            {"controller": {"level": "joint"}},
            "controller.policy",
            "is missing (level and options need a policy)",
        ),
        (
            {"controller": {"options": {"s_l": 0.1}}},
            "controller.policy",
            "is missing (level and options need a policy)",
        ),
        ({"controller": {"policy": 5}}, "controller.policy", 'must be "module:factory", got 5'),
        (
            {"controller": {"policy": "const"}},
            "controller.policy",
            "must be \"module:factory\", got 'const'",
        ),
        (
            {"controller": {"policy": ":make"}},
            "controller.policy",
            "must be \"module:factory\", got ':make'",
        ),
        (
            {"controller": {"policy": "const:make", "level": "tick"}},
            "controller.level",
            "must be one of stride, joint, got 'tick'",
        ),
        (
            {"controller": {"policy": "const:make", "options": 3}},
            "controller.options",
            "must be a table, got 3",
        ),
    ],
)
def test_refusal_names_file_key_and_rule_exactly(data, key, message):
    with pytest.raises(ScenarioError) as err:
        scenario_from_dict(data, source="bad.toml")
    assert str(err.value) == f"bad.toml: {key}: {message}"


@pytest.mark.parametrize(
    "controller",
    [
        {"n_p": 1, "n_c": 1},  # the smallest horizons
        {"n_c": 1},
        {"n_p": 3, "n_c": 3},  # n_c = n_p
        {"n_c": 30},  # n_c = the default n_p
        {"q_weight": [0.5, 0.25, 1e-6]},  # > 0, below 1
        {"r_weight": [0.0, 0.0, 0.0]},  # R = 0 is allowed
        {"r_weight": [0.5, 0.0, 0.25]},
        {"qp_solver": "daqp"},
        {"qp_solver": "quadprog"},
        {"qp_solver": "osqp"},
    ],
)
def test_horizons_and_weights_on_their_boundaries_are_accepted(controller):
    mpc = scenario_from_dict({"controller": controller}).controller.mpc
    for k, v in controller.items():
        got = getattr(mpc, k)
        assert (list(got) if isinstance(got, tuple) else got) == v


def test_non_negative_values_at_zero_are_accepted():
    s = scenario_from_dict({"physics": {"settle": 0.0}, "run": {"seed": 0, "settle_time": 0.0}})
    assert (s.physics.settle, s.run.seed, s.run.settle_time) == (0.0, 0, 0.0)


def test_a_policy_alone_is_a_stride_plugin_without_options():
    assert scenario_from_dict({}).plugin is None
    s = scenario_from_dict({"controller": {"policy": "const:make"}})
    assert s.plugin == PluginSpec(policy="const:make", level="stride", options={})


def test_plugin_options_are_copied():
    opts = {"s_l": 0.1}
    s = scenario_from_dict({"controller": {"policy": "c:make", "level": "joint", "options": opts}})
    assert s.plugin == PluginSpec(policy="c:make", level="joint", options={"s_l": 0.1})
    opts["s_l"] = 0.2
    assert s.plugin.options == {"s_l": 0.1}


def test_an_override_keeps_the_plugin_keys_it_does_not_name_for_the_same_policy():
    s = scenario_from_dict(
        {"controller": {"policy": "c:make", "level": "joint", "options": {"k": 1}}}
    )
    assert with_overrides(s, controller={"level": "stride"}).plugin == PluginSpec(
        policy="c:make", level="stride", options={"k": 1}
    )
    assert with_overrides(s, controller={"options": {"k": 2}}).plugin == PluginSpec(
        policy="c:make", level="joint", options={"k": 2}
    )
    # Another policy starts from the defaults (the old one's level and options are its own).
    assert with_overrides(s, controller={"policy": "d:make"}).plugin == PluginSpec(
        policy="d:make", level="stride", options={}
    )
    assert with_overrides(s, controller={"policy": "c:make"}).plugin == s.plugin
    assert with_overrides(s, controller={"policy": None}).plugin is None  # back to the MPC
    plain = scenario_from_dict({})
    assert with_overrides(plain, controller={"policy": "d:make"}).plugin == PluginSpec(
        policy="d:make", level="stride", options={}
    )


_TRIPOD_OFFSETS = "[0.0, 0.5, 0.0, 0.5, 0.0, 0.5]"


@pytest.mark.parametrize(
    "text, message",
    [
        (
            f'[gait]\ntype = "custom"\nduty = 1.5\noffsets = {_TRIPOD_OFFSETS}\n',
            "gait.duty: must be in (0, 1), got 1.5",
        ),
        (
            '[gait]\ntype = "custom"\nduty = 0.5\n',
            'gait.offsets: is missing (type = "custom" needs duty and offsets)',
        ),
        (
            f'[gait]\ntype = "custom"\noffsets = {_TRIPOD_OFFSETS}\n',
            'gait.duty: is missing (type = "custom" needs duty and offsets)',
        ),
        (
            "[gait]\nduty = 0.5\n",
            "gait.duty: is allowed only with type = \"custom\", got type = 'tripod'",
        ),
        (
            '[gait]\ntype = "custom"\nduty = 0.5\noffsets = [0.0, 0.6, 0.0, 0.5, 0.0, 0.5]\n',
            "gait.offsets[1]: must be in [0, duty = 0.5] (a swing of 1 - duty that ends inside "
            "the stride period), got 0.6",
        ),
        (
            "[gait]\nsuction_engage = 0.005\n",
            "gait.suction_engage: must be in (suction_lead = 0.01, T/2) s, got 0.005",
        ),
        (
            '[[gait.switch]]\nat = 2.0\ntype = "wave"\n'
            '[[gait.switch]]\nat = 1.0\ntype = "ripple"\n',
            "gait.switch[1].at: must be finite, >= 0 and after the previous switch (2.0 s), "
            "got 1.0",
        ),
    ],
)
def test_a_gait_refusal_names_the_file_and_the_gait_key(tmp_path, text, message):
    p = _write(tmp_path, text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(str(p))
    assert str(err.value) == f"{p}: {message}"
