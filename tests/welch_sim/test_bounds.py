"""The sanity bounds of values that cannot mean what they say: the swing lift beyond the
leg's reach, a payload beyond a loose upper bound (six joint-2 servos at their torque
limit in the nominal six-leg stance), a fall tilt that is not an angle. Each bound
is checked against a derivation of its own (forward kinematics, the quasi-static servo
torques, MuJoCo's compiled masses), and every shipped scenario's value lies inside it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from controllers.gait import max_lift_height
from controllers.geometry import RobotGeometry
from controllers.params import load_params
from controllers.statics import LegMasses, servo_torques
from welch_sim.cli import main
from welch_sim.exceptions import ScenarioError
from welch_sim.model import load_model_params, load_scene
from welch_sim.runner import max_payload_kg, prepare
from welch_sim.scenario import load_scenario, scenario_from_dict, shipped_scenarios

GEOM = RobotGeometry.from_params()


def _fk_lift() -> tuple[float, float]:
    """``(lift, q3)`` by forward kinematics alone: joint 2 at its upper limit, the cup kept
    parallel to the support (q4 = -(q2 + q3)); the knee q3 that puts the foot over p0
    horizontally gives the lift at which the raised nominal foot leaves joint 2's range."""
    q2 = GEOM.joint_upper[1]
    p0 = GEOM.nominal_foot_in_body[0]

    def foot(q3):
        q = np.zeros((6, 4))
        q[:, 1], q[:, 2], q[:, 3] = q2, q3, -(q2 + q3)
        return GEOM.foot_in_body(q)[0]

    q3 = brentq(lambda a: foot(a)[0] - p0[0], -math.pi / 2, 0.0)
    return foot(q3)[2] - p0[2], q3


def _mujoco_payload_kg() -> float:
    """Six joint-2 servos at their torque limit, each holding a sixth of the weight L2
    ahead of it, less the robot's mass as MuJoCo compiled it."""
    mp = load_model_params()
    robot_kg = float(load_scene("floor").body_mass.sum())
    return 6.0 * mp.actuator.force_limit / (9.81 * GEOM.l2) - robot_kg


def test_the_lift_bound_is_where_joint_2_reaches_its_upper_limit_over_the_nominal_foot():
    lift, q3 = _fk_lift()
    assert GEOM.joint_lower[2] <= q3 <= GEOM.joint_upper[2]
    assert max_lift_height(GEOM) == pytest.approx(lift, abs=1e-6)


def test_the_payload_bound_puts_six_joint_2_servos_at_their_torque_limit():
    mp = load_model_params()
    robot_kg = float(load_scene("floor").body_mass.sum())  # as MuJoCo compiled it
    limit = max_payload_kg(load_params())
    weight = (robot_kg + limit) * 9.81
    # Six cups share the weight in the nominal stance; the legs' own weight left out.
    wrench = np.zeros((6, 6))
    wrench[:, 2] = weight / 6.0
    massless = LegMasses(mass=(0.0,) * 5, com=((0.0, 0.0, 0.0),) * 5)
    tau = servo_torques(GEOM, massless, np.zeros((6, 4)), np.zeros(3), wrench)
    np.testing.assert_allclose(np.abs(tau[:, 1]), mp.actuator.force_limit, rtol=1e-9)
    np.testing.assert_allclose(tau[:, 2:], 0.0, atol=1e-9)  # joints 3 and 4 carry none


def test_every_shipped_scenario_is_inside_the_bounds():
    limit = max_payload_kg(load_params())
    for name in shipped_scenarios():
        s = load_scenario(name)
        assert 0.0 < s.controller.gait.lift_height <= max_lift_height(GEOM), name
        assert 0.0 <= s.physics.payload_kg <= limit, name
        assert 0.0 < s.physics.fall_tilt <= math.pi, name


KIN = '[run]\nmode = "kinematic"\nduration = 1.0\n'
# The bounds the messages must state, derived as in the tests above (not the code's)
LIFT = _fk_lift()[0]
PAYLOAD = _mujoco_payload_kg()


@pytest.mark.parametrize(
    "text, fragment",
    [
        (KIN + "[gait]\nlift_height = 0.5\n", f"gait.lift_height: must be in (0, {LIFT:.4f}] m"),
        (KIN + "[gait]\nlift_height = 5.0\n", f"gait.lift_height: must be in (0, {LIFT:.4f}] m"),
        ("[physics]\npayload_kg = 1e6\n", f"physics.payload_kg: must be in [0, {PAYLOAD:.1f}] kg"),
        ("[physics]\nfall_tilt = 1e9\n", "physics.fall_tilt: must be in (0, 3.14159] rad"),
        ("[physics]\nfall_tilt = 0.0\n", "physics.fall_tilt: must be in (0, 3.14159] rad"),
        (
            "[physics]\nfall_height_fraction = 1.5\n",
            "physics.fall_height_fraction: must be in [0, 1] (of the nominal height)",
        ),
    ],
)
def test_implausible_values_exit_2_naming_the_range(tmp_path, capsys, text, fragment):
    scen = tmp_path / "s.toml"
    scen.write_text(text)
    code = main(["run", str(scen), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err, err
    assert err.startswith(f"welch-sim: {scen}: {fragment}"), err
    assert not (tmp_path / "out").exists()


def test_values_at_the_ends_of_the_bounds_are_taken():
    kin = {"run": {"mode": "kinematic", "duration": 1.0}}
    prepare(scenario_from_dict({**kin, "gait": {"lift_height": max_lift_height(GEOM)}}))
    prepare(scenario_from_dict({**kin, "physics": {"payload_kg": max_payload_kg(load_params())}}))
    assert scenario_from_dict({"physics": {"fall_tilt": math.pi}}).physics.fall_tilt == math.pi
    with pytest.raises(ScenarioError, match="fall_tilt"):
        scenario_from_dict({"physics": {"fall_tilt": math.pi + 1e-9}})
