"""Wall to floor at the inside corner (scenario ``wall_to_floor``, scene ``corner_wall``):
the first phases in physics (default suite), the whole of it (slow)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import controllers.corner_descent as corner_descent
from welch_sim.scenario import load_scenario, with_overrides
from welch_sim.surfaces import FLOOR, NONE, WALL

SCENARIO = "wall_to_floor"
WALL_X = 1.0  # corner_wall: the wall 1 m ahead of the floor's origin


def _run(transition, duration=None):
    s = load_scenario(SCENARIO)
    if duration is not None:
        s = with_overrides(s, run={"duration": duration})
    return transition.run(s, corner_descent)


@pytest.fixture(scope="module")
def first_phases(transition):
    """Every cup closer in on the wall, the body away from it to the pitch's top, leg 5
    onto the floor (the first cup handed back)."""
    c = corner_descent.make()
    labels = [s.label for s in c.transition.plan.steps]
    t_end = c.transition.segments[labels.index("undo: leg 5: wall, closer in")].t1
    return _run(transition, round(t_end - 0.05, 2))


def test_first_phases_hold_every_check(first_phases, transition):
    res, summary, _, c = first_phases
    assert not res.fell and not res.diverged
    transition.check_clean(summary)
    held = res.surfaces.held[: res.n]
    assert (held[0] == WALL).all()
    assert held[-1].tolist() == [WALL, WALL, WALL, WALL, FLOOR, WALL]
    assert transition.off_plan(res, c.transition) == 0
    assert summary["final_surface"] is None


def test_first_phases_body_where_the_plan_puts_it(first_phases, transition):
    """At the pitch's top (0.4275 m from the wall, the plan's height from the measured
    start), still facing the glass."""
    _, _, plant, c = first_phases
    pos, rot = transition.base(plant)
    pose = c.transition.plan.steps[6].pose  # "undo: body to the wall stance"
    assert WALL_X - pos[0] == pytest.approx(pose[0], abs=0.01)
    assert pos[2] == pytest.approx(pose[1], abs=0.01)
    assert rot[:, 2] @ [-1.0, 0.0, 0.0] > math.cos(0.03)


@pytest.mark.slow
def test_whole_descent_ends_with_six_cups_on_the_floor(transition):
    res, summary, plant, c = _run(transition)
    assert not res.fell and not res.diverged
    transition.check_clean(summary)
    assert summary["final_surface"] == "floor"
    assert summary["transition_time_s"] is not None and summary["transition_time_s"] > 0
    assert transition.off_plan(res, c.transition) == 0
    # The switch to the floor's frame after the transition and its hold.
    assert [w for _, w in res.events] == ["support frame: floor"]
    assert res.events[0][0] == pytest.approx(c.transition.duration + c.hold, abs=0.011)
    held = res.surfaces.held[: res.n]
    assert (held[-1] == FLOOR).all() and NONE not in held[-1]
    # Body normal vertical, the body at the nominal height on the floor, the plan's
    # approach distance (0.515 m) from the wall.
    pos, rot = transition.base(plant)
    assert rot[:, 2] @ [0.0, 0.0, 1.0] > math.cos(0.03)
    assert pos[2] == pytest.approx(c.geom.height, abs=0.01)
    assert WALL_X - pos[0] == pytest.approx(c.design.approach_distance, abs=0.01)
    # Measured in the floor's frame at the end (the world's x, y), in the wall's at the
    # start (x along the wall = world -y, y up = world z).
    np.testing.assert_allclose(res.pose[res.n - 1, :2], pos[:2], atol=1e-3)
    assert res.pose[0, 1] == pytest.approx(0.515, abs=0.015)
