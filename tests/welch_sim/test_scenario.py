"""Scenario files: defaults, shipped files, and one-line errors for bad input."""

from __future__ import annotations

import pytest

from welch_sim.exceptions import ScenarioError
from welch_sim.scenario import load_scenario, scenario_from_dict, shipped_scenarios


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
        ("[controller]\nn_p = 0\n", ["controller.n_p", ">= 1"]),
        ("[controller]\nn_c = 0\n", ["controller.n_c", ">= 1"]),
        ("[controller]\nn_p = 3\nn_c = 4\n", ["controller.n_c", "<= controller.n_p"]),
        ("[controller]\nts = 0.0\n", ["controller.ts", "> 0"]),
        ("[controller]\nts = 0.001\n", [": physics.timestep: must be <= controller.ts"]),
        # 3.33 physics steps per 10 ms tick: the physics would run 9 ms of every 10.
        ("[physics]\ntimestep = 0.003\n", [": physics.timestep: must divide controller.ts"]),
        ("[controller]\nts = 0.015\n", ["physics.timestep", "whole steps", "0.002"]),
        ("[controller]\nq_weight = [10.0, 0.0, 10.0]\n", ["controller.q_weight", "positive"]),
        ("[controller]\nr_weight = [500.0, -1.0, 500.0]\n", ["controller.r_weight", ">= 0"]),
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
