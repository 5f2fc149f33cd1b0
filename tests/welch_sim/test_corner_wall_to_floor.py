"""Wall to floor at the inside corner (scenario ``wall_to_floor``, scene ``corner_wall``):
the first phases in physics (default suite), the whole of it (slow)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import controllers.corner_descent as corner_descent
from welch_sim.metrics import summarize
from welch_sim.model.scene import base_body_id
from welch_sim.runner import default_plant_factory, run_loop
from welch_sim.scenario import load_scenario, with_overrides
from welch_sim.surfaces import FLOOR, NONE, WALL

SCENARIO = "wall_to_floor"
WALL_X = 1.0  # corner_wall: the wall 1 m ahead of the floor's origin
CODE = {"floor": FLOOR, "wall": WALL}
CLEAN = (
    "joint_limit_violations",
    "link_surface_contacts",
    "self_collisions",
    "cup_detachments",
    "cup_both_planes_ticks",
    "command_clamps",
)


def _run(duration=None):
    made, captured = {}, {}
    make = corner_descent.make

    def wrapped(**options):
        made["c"] = c = make(**options)
        return c

    def factory(sc, geom, params):
        captured["plant"] = plant = default_plant_factory(sc, geom, params)
        return plant

    s = load_scenario(SCENARIO)
    if duration is not None:
        s = with_overrides(s, run={"duration": duration})
    mp = pytest.MonkeyPatch()
    mp.setattr(corner_descent, "make", wrapped)
    try:
        res = run_loop(s, plant_factory=factory)
    finally:
        mp.undo()
    return res, summarize(res), captured["plant"], made["c"]


def _held_as_planned(res, c):
    """Ticks at which a cup the plan says holds a plane does not hold it (the moving cup,
    from its release to its settle, is not counted)."""
    tr = c.transition
    held = res.surfaces.held[: res.n]
    bad = 0
    for k in range(res.n):
        plan = tr.surface_of_cups(res.t[k] - tr.t0)
        bad += sum(p is not None and held[k, j] != CODE[p] for j, p in enumerate(plan))
    return bad


def _base(plant):
    b = base_body_id(plant.model)
    return np.array(plant.data.xpos[b]), np.array(plant.data.xmat[b]).reshape(3, 3)


@pytest.fixture(scope="module")
def first_phases():
    """Every cup closer in on the wall, the body away from it to the pitch's top, leg 5
    onto the floor (the first cup handed back)."""
    c = corner_descent.make()
    labels = [s.label for s in c.transition.plan.steps]
    t_end = c.transition.segments[labels.index("undo: leg 5: wall, closer in")].t1
    return _run(round(t_end - 0.05, 2))


def test_first_phases_hold_every_check(first_phases):
    res, summary, _, c = first_phases
    assert not res.fell and not res.diverged
    for key in CLEAN:
        assert summary[key] == 0, key
    held = res.surfaces.held[: res.n]
    assert (held[0] == WALL).all()
    assert held[-1].tolist() == [WALL, WALL, WALL, WALL, FLOOR, WALL]
    assert _held_as_planned(res, c) == 0
    assert summary["final_surface"] is None


def test_first_phases_body_where_the_plan_puts_it(first_phases):
    """At the pitch's top (0.4275 m from the wall, the plan's height from the measured
    start), still facing the glass."""
    _, _, plant, c = first_phases
    pos, rot = _base(plant)
    pose = c.transition.plan.steps[6].pose  # "undo: body to the wall stance"
    assert WALL_X - pos[0] == pytest.approx(pose[0], abs=0.01)
    assert pos[2] == pytest.approx(pose[1], abs=0.01)
    assert rot[:, 2] @ [-1.0, 0.0, 0.0] > math.cos(0.03)


@pytest.mark.slow
def test_whole_descent_ends_with_six_cups_on_the_floor():
    res, summary, plant, c = _run()
    assert not res.fell and not res.diverged
    for key in CLEAN:
        assert summary[key] == 0, key
    assert summary["final_surface"] == "floor"
    assert summary["transition_time_s"] is not None and summary["transition_time_s"] > 0
    assert _held_as_planned(res, c) == 0
    # The switch to the floor's frame after the transition and its hold.
    assert [w for _, w in res.events] == ["support frame: floor"]
    assert res.events[0][0] == pytest.approx(c.transition.duration + c.hold, abs=0.011)
    held = res.surfaces.held[: res.n]
    assert (held[-1] == FLOOR).all() and NONE not in held[-1]
    # Body normal vertical, the body at the nominal height on the floor, the plan's
    # approach distance (0.515 m) from the wall.
    pos, rot = _base(plant)
    assert rot[:, 2] @ [0.0, 0.0, 1.0] > math.cos(0.03)
    assert pos[2] == pytest.approx(c.geom.height, abs=0.01)
    assert WALL_X - pos[0] == pytest.approx(c.design.approach_distance, abs=0.01)
    # Measured in the floor's frame at the end (the world's x, y), in the wall's at the
    # start (x along the wall = world -y, y up = world z).
    np.testing.assert_allclose(res.pose[res.n - 1, :2], pos[:2], atol=1e-3)
    assert res.pose[0, 1] == pytest.approx(0.515, abs=0.015)
