"""Speed-limited servos: the plant's profile velocity, the per-step check and a reference
faster than the robot (physics.servo_model = "speed_limited").

The no-load speeds are read from models/welch/params.toml here; every joint rate is
checked by the test itself at every physics step (a plant that records them), not
taken from the monitor's count.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np
import pytest

from controllers.interface import Action
from welch_sim.metrics import summarize
from welch_sim.monitor import speed_check
from welch_sim.runner import default_plant_factory, run_loop
from welch_sim.scenario import load_scenario, scenario_from_dict, with_overrides

REPO = Path(__file__).resolve().parents[2]
_ACT = tomllib.loads((REPO / "models" / "welch" / "params.toml").read_text())["actuator"]
NO_LOAD = np.array([_ACT["no_load_speed"]] * 3 + [_ACT["cup_no_load_speed"]])
PROFILE = np.array([_ACT["speed"]] * 3 + [_ACT["cup_speed"]])


def test_speed_check_counts_every_joint_step_over_its_no_load_speed():
    qd = np.zeros((5, 6, 4))
    qd[0, 0, 0] = 1.01 * NO_LOAD[0]
    qd[1, 0, 0] = -1.2 * NO_LOAD[0]  # either direction
    qd[2, 3, 3] = 0.99 * NO_LOAD[3]  # below: not counted
    qd[3, 5, 2] = 2.0 * NO_LOAD[2]
    c = speed_check(qd, NO_LOAD)
    assert c.over == 3
    assert c.max_ratio == pytest.approx(2.0)


def _plant(servo_model: str):
    s = load_scenario("paper")
    s = with_overrides(s, physics={"servo_model": servo_model})
    from welch_sim.runner import make_geometry

    geom, params = make_geometry(s)
    plant = default_plant_factory(s, geom, params)
    plant.reset((0.0, 0.0, 0.0), settle=0.2)
    return plant


def test_a_speed_limited_servo_moves_its_joint_no_faster_than_its_profile_velocity():
    plant = _plant("speed_limited")
    q = np.zeros((6, 4))
    q[:, 0] = 0.5  # every yaw joint asked to jump 0.5 rad in one tick
    q0 = plant.joint_positions()[:, 0].copy()
    moved = []
    for k in range(30):
        plant.apply(0.01 * k, Action(q=q, suction=np.ones(6)))
        moved.append(plant.joint_positions()[:, 0].copy())
    moved = np.array(moved)
    # The servo target ramps at the profile speed: after k ticks at most speed * k * ts.
    travel = moved - q0
    bound = PROFILE[0] * 0.01 * np.arange(1, 31)[:, None]
    assert np.all(travel <= bound + 0.01)  # a centiradian of servo lag/overshoot
    assert travel[-1].min() == pytest.approx(0.5, abs=0.02)  # and it gets there
    ideal = _plant("ideal")
    ideal.apply(0.0, Action(q=q, suction=np.ones(6)))
    ideal.apply(0.01, Action(q=q, suction=np.ones(6)))
    # The ideal servo follows the ramp: three times farther than the profile allows.
    assert np.all(ideal.joint_positions()[:, 0] - q0 > 3 * PROFILE[0] * 0.02)


def _line(duration: float, servo_model: str):
    return scenario_from_dict(
        {
            "run": {"mode": "physics", "duration": duration},
            "reference": {
                "type": "line",
                "start": [0.0, 0.0],
                "velocity": [1.0, 0.0],
                "duration": 8.0,
            },
            "initial": {"pose": [0.0, 0.0, 0.0]},
            "physics": {"servo_model": servo_model},
        },
        source="line_1_m_s",
    )


def test_a_1_m_s_line_with_speed_limited_servos_is_followed_as_fast_as_they_allow():
    s = _line(4.0, "speed_limited")
    seen = []

    def factory(sc, geom, params):
        plant = default_plant_factory(sc, geom, params)
        apply = plant.apply

        def recording_apply(t, action):
            tick = apply(t, action)
            seen.append(np.abs(tick.qd_steps).max(axis=0).copy())  # every physics step
            return tick

        plant.apply = recording_apply
        return plant

    res = run_loop(s, plant_factory=factory)
    summary = summarize(res)
    peak = np.max(seen, axis=0)  # (6, 4) over every physics step of the run
    assert np.all(peak <= NO_LOAD), peak / NO_LOAD
    assert len(seen) == res.n == 400
    assert not res.fell
    assert int(res.detached.sum()) == 0
    assert int(res.violations.sum()) == 0
    assert summary["reference_too_fast"] is True
    assert summary["servo_model"] == "speed_limited"
    assert summary["joint_speed_over_limit_steps"] == 0
    # The robot is left behind by the reference: 4 m asked, far less walked.
    walked = res.pose[-1, 0] - res.pose[0, 0]
    assert 0.05 < walked < 1.0
    assert summary["final_position_error_m"] > 3.0


def test_ideal_servos_are_labelled_as_the_papers_and_report_their_speeds():
    s = with_overrides(load_scenario("paper"), run={"duration": 3.0})
    summary = summarize(run_loop(s))
    assert summary["servo_model"] == "ideal (paper)"
    assert summary["reference_too_fast"] is None
    # The paper's own gait moves its joints faster than this servo class can.
    assert summary["max_joint_speed_ratio"] > 1.0
    assert summary["joint_speed_over_limit_steps"] > 0


@pytest.mark.parametrize("mode", ["physics", "kinematic"])
def test_the_summary_labels_the_servo_options_only_where_they_act(mode):
    """The governor exists with speed-limited servos, the targets' lead only where the
    servos ramp over a tick (physics): elsewhere the labels are null, not the settings."""
    lead = [0.001, 0.002, 0.003, 0.004]
    for servo in ("speed_limited", "ideal"):
        s = with_overrides(
            load_scenario("paper"),
            run={"duration": 0.1, "mode": mode},
            controller={"servo_lead": lead, "servo_governor": "turn_first"},
            physics={"servo_model": servo},
        )
        m = summarize(run_loop(s))
        assert m["servo_governor"] == ("turn_first" if servo == "speed_limited" else None)
        assert m["servo_lead_s"] == (lead if mode == "physics" else None)
