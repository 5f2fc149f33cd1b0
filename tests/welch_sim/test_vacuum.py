"""Vacuum cups (cup_model = "vacuum"): the seal, the build-up and what happens before it.

Expectations from the cup values of models/welch/params.toml read here and closed-form
first-order vacuum build-up, not from the plant's own report.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from controllers.geometry import TRIPOD_A
from controllers.ik import leg_ik
from controllers.interface import Action
from welch_sim.runner import default_plant_factory, has_fallen, make_geometry
from welch_sim.scenario import load_scenario, with_overrides
from welch_sim.vacuum import HOLD_LEVEL

REPO = Path(__file__).resolve().parents[2]
_P = tomllib.loads((REPO / "models" / "welch" / "params.toml").read_text())
CUP = _P["cup"]
A = np.zeros(6, dtype=bool)
A[list(TRIPOD_A)] = True


def _plant(scenario: str, cup_model: str):
    s = with_overrides(load_scenario(scenario), physics={"cup_model": cup_model})
    geom, params = make_geometry(s)
    plant = default_plant_factory(s, geom, params)
    plant.reset((0.0, 0.0, 0.0), settle=0.5)
    return s, geom, plant


def test_a_sealed_cup_builds_its_vacuum_with_the_seal_time_constant():
    _, _, plant = _plant("paper", "vacuum")
    vac = plant.vacuum
    assert np.all(vac.level == 1.0)  # every cup sealed on the floor after the settle
    vac.level[:] = 0.0  # valves just opened on sealed cups
    n_ticks = 10
    for k in range(n_ticks):
        plant.apply(0.01 * k, Action(q=np.zeros((6, 4)), suction=np.ones(6)))
    t = 0.01 * n_ticks
    expected = 1.0 - math.exp(-t / CUP["seal_time"])  # exact for the discrete update too
    np.testing.assert_allclose(vac.level, expected, rtol=1e-9)
    # Released, the vacuum decays with the release time constant.
    for k in range(n_ticks, 2 * n_ticks):
        plant.apply(0.01 * k, Action(q=np.zeros((6, 4)), suction=np.zeros(6)))
    decayed = expected * math.exp(-t / CUP["release_time"])
    np.testing.assert_allclose(vac.level, decayed, rtol=1e-9)


class _Data:
    """The two arrays VacuumCups reads of MjData: cup-face centres and orientations."""

    def __init__(self, centre_height, tilt, support_pos, support_rot, nsite=64):
        n = support_rot[:, 2]
        c, s = math.cos(tilt), math.sin(tilt)
        face = support_rot @ np.array([[1, 0, 0], [0, c, -s], [0, s, c]])  # tilted about x
        self.site_xpos = np.tile(support_pos + centre_height * n, (nsite, 1))
        self.site_xmat = np.tile(face.reshape(9), (nsite, 1))


@pytest.mark.parametrize("scene", ["paper", "wall_climb"])
def test_a_cup_standing_on_its_lip_within_the_seal_angle_seals(scene):
    """A flat face of radius r tilted by a on its lip has its centre r sin(a) above the
    glass: 2.4 mm at 0.8 of the seal angle, beyond the 2 mm gap, and still sealed."""
    _, _, plant = _plant(scene, "vacuum")
    vac = plant.vacuum
    pos, rot = vac.support_pos, plant.support_rot
    angle, gap, r = CUP["seal_angle"], CUP["adhesion_distance"], CUP["radius"]
    for a in (0.5 * angle, 0.8 * angle, 0.99 * angle):
        on_lip = r * math.sin(a)  # centre height of a face touching with its lowest point
        assert vac.seal_state(_Data(on_lip, a, pos, rot)).all()
        assert vac.seal_state(_Data(on_lip + 0.99 * gap, a, pos, rot)).all()
        assert not vac.seal_state(_Data(on_lip + 1.01 * gap, a, pos, rot)).any()
    assert r * math.sin(0.8 * angle) > gap  # the centre alone would not have sealed


@pytest.mark.parametrize("scene", ["paper", "wall_climb"])
def test_a_tilted_cup_never_seals(scene):
    _, _, plant = _plant(scene, "vacuum")
    vac = plant.vacuum
    pos, rot = vac.support_pos, plant.support_rot
    angle, gap = CUP["seal_angle"], CUP["adhesion_distance"]
    assert vac.seal_state(_Data(0.0, 0.5 * angle, pos, rot)).all()
    assert not vac.seal_state(_Data(0.0, 1.5 * angle, pos, rot)).any()  # tilted
    assert not vac.seal_state(_Data(1.5 * gap, 0.0, pos, rot)).any()  # too far
    assert vac.seal_state(_Data(0.5 * gap, 0.0, pos, rot)).all()
    vac.level[:] = 0.0
    tilted = _Data(0.0, 1.5 * angle, pos, rot)
    for k in range(500):  # valves open for a second: no vacuum without a seal
        vac.step(tilted, np.ones(6), 0.002 * k)
    assert np.all(vac.level == 0.0)
    assert vac.report()["causes"]["never_sealed"] == 0  # still open: not yet counted
    vac.step(tilted, np.zeros(6), 1.0)  # the valves close: an opening that never sealed
    # (the valves were open since the reset, which found the cups sealed: no new opening)
    flat = _Data(0.0, 0.0, pos, rot)
    vac.step(tilted, np.ones(6), 1.002)  # reopened tilted
    vac.step(tilted, np.zeros(6), 1.004)  # and closed again without a seal
    assert vac.report()["causes"]["never_sealed"] == 6
    for k in range(100):
        vac.step(flat, np.ones(6), 1.006 + 0.002 * k)
    assert np.all(vac.level > HOLD_LEVEL)


def test_a_cup_held_tilted_on_the_floor_builds_no_vacuum():
    s, geom, plant = _plant("paper", "vacuum")
    feet = np.array(geom.nominal_foot_in_body, dtype=float)
    feet[0, 2] += 0.003  # leg 1's face centre 3 mm above the floor
    q = leg_ik(feet, geom).q
    q[0, 3] += 2.5 * CUP["seal_angle"]  # and its cup pitched: the rim touches the floor
    for k in range(30):  # lift it with the valve closed, then open it
        plant.apply(0.01 * k, Action(q=q, suction=np.where(np.arange(6) == 0, 0.0, 1.0)))
    plant.vacuum.level[0] = 0.0
    for k in range(30, 80):
        plant.apply(0.01 * k, Action(q=q, suction=np.ones(6)))
    assert plant.vacuum.level[0] < 1e-6
    assert plant.cup_contacts()[0]  # it does touch: contact alone does not seal
    assert plant.vacuum.level[1:].min() >= HOLD_LEVEL


def _lift_a_after(plant, s, geom, wait: float, duration: float = 1.5) -> bool:
    """Tripod B just landed (valves open, no vacuum); tripod A lifts after ``wait`` s.
    Whether the robot falls off the wall."""
    feet = np.array(geom.nominal_foot_in_body, dtype=float)
    lifted = feet.copy()
    lifted[A, 2] += 0.04
    q_lift = leg_ik(lifted, geom).q
    if plant.vacuum is not None:
        plant.vacuum.level[~A] = 0.0
    for k in range(int(round(duration / 0.01))):
        t = 0.01 * k
        lift = t >= wait
        plant.apply(
            t, Action(q=q_lift if lift else np.zeros((6, 4)), suction=np.where(A & lift, 0.0, 1.0))
        )
        if has_fallen(plant, s.physics):
            return True
    return False


def test_a_robot_lifting_its_other_cups_before_the_new_ones_seal_falls_off_the_wall():
    # Three cups hold the weight W by friction when mu * 3 * F * v >= W, so the landed
    # tripod needs t = -seal_time ln(1 - W / (3 mu F)) of vacuum build-up.
    mass = sum(_P["mass"][k] for k in ("coxa", "femur", "tibia", "shank", "cup")) * 6
    weight = (mass + _P["mass"]["body"]) * 9.81
    mu, force = _P["contact"]["friction"], CUP["adhesion_force"]
    t_needed = -CUP["seal_time"] * math.log(1.0 - weight / (3 * mu * force))
    assert 0.005 < t_needed < 0.05
    s, geom, plant = _plant("wall_climb", "vacuum")
    assert _lift_a_after(plant, s, geom, wait=0.0)  # lifted before the seal: falls
    s, geom, plant = _plant("wall_climb", "vacuum")
    assert not _lift_a_after(plant, s, geom, wait=4 * t_needed)  # after it: holds
    s, geom, plant = _plant("wall_climb", "ideal")
    assert not _lift_a_after(plant, s, geom, wait=0.0)  # the ideal cup holds at once


def test_ideal_is_the_default_and_has_no_vacuum_state():
    _, _, plant = _plant("paper", "ideal")
    assert plant.vacuum is None
    assert load_scenario("wall_climb").physics.cup_model is None
    assert CUP["model"] == "ideal"


@pytest.mark.parametrize("model", ["vacuum"])
def test_the_summary_reports_seal_times_and_causes(model):
    from welch_sim.metrics import summarize
    from welch_sim.runner import run_loop

    s = with_overrides(load_scenario("paper"), run={"duration": 2.0}, physics={"cup_model": model})
    summary = summarize(run_loop(s))
    assert summary["cup_model"] == "vacuum"
    cups = summary["cup_seals"]
    assert [c["leg"] for c in cups] == [1, 2, 3, 4, 5, 6]
    # Tripod A lifts and lands at least twice in 2 s; each landing is timed from its
    # valve opening (suction_engage before touch-down) to the holding level.
    t_hold = -CUP["seal_time"] * math.log(1.0 - HOLD_LEVEL)
    for c in cups:
        assert c["seals"] >= 1
        assert t_hold <= c["seal_time_median_s"] <= t_hold + 0.1
    assert set(summary["cup_detachment_causes"]) == {
        "pulled_off",
        "lost_before_holding",
        "never_sealed",
    }


def test_vacuum_cups_hold_their_landed_feet_until_sealed_ideal_cups_do_not():
    from welch_sim.runner import with_landing_hold

    s = load_scenario("wall_climb")
    _, params = make_geometry(s)
    assert with_landing_hold(s, params).controller.gait.landing_hold == 0.0
    vac = with_overrides(s, physics={"cup_model": "vacuum"})
    t_hold = -CUP["seal_time"] * math.log(1.0 - HOLD_LEVEL)  # 0.14 s to the holding level
    assert with_landing_hold(vac, params).controller.gait.landing_hold == pytest.approx(t_hold)
    mine = with_overrides(vac, gait={"landing_hold": 0.05})
    assert with_landing_hold(mine, params).controller.gait.landing_hold == 0.05
    # the controller any caller builds (the CLI, an environment, a test) resolves it too
    from welch_sim.runner import make_controller

    geom, _ = make_geometry(vac)
    assert make_controller(vac, geom).gait.config.landing_hold == pytest.approx(t_hold)


def test_a_landed_cup_stepped_off_the_glass_before_it_seals_is_lost():
    """On the wall the measured surface is millimetres beyond the nominal one: stepping a
    just-landed foot back to the nominal surface (landing_hold = 0) pulls leg 2's cup off
    the glass at t = 5.36 s with its vacuum at a third; held until sealed, every cup holds."""
    from welch_sim.metrics import summarize
    from welch_sim.runner import run_loop

    s = with_overrides(
        load_scenario("wall_climb"), physics={"cup_model": "vacuum"}, run={"duration": 5.6}
    )
    stepped = summarize(run_loop(with_overrides(s, gait={"landing_hold": 0.0})))
    assert stepped["cup_detachments"] >= 1
    assert stepped["cup_detachment_causes"]["lost_before_holding"] >= 1
    held = summarize(run_loop(s))
    assert held["cup_detachments"] == 0
    assert sum(held["cup_detachment_causes"].values()) == 0
    assert not held["fell"] and held["joint_limit_violations"] == 0
