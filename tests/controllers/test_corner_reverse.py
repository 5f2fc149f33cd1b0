"""Wall to floor: the floor-to-wall plan backwards (controllers/corner_plan.py
reversed_plan) and its controller (controllers/corner_descent.py), without physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.corner_descent import DESCENT_PRESS, CornerDescent, make, measured_plan
from controllers.corner_plan import (
    TransitionDesign,
    check_plan,
    floor_to_wall_plan,
    plan_states,
    reversed_plan,
    wall_to_floor_plan,
)
from controllers.geometry import RobotGeometry

GEOM = RobotGeometry.from_params()
STOP = (0.0, 0.515, math.pi / 3)  # wall_to_floor's stop (the wall's frame)


def test_reversed_plan_passes_through_the_forward_states_backwards():
    fwd = floor_to_wall_plan(GEOM)
    rev = reversed_plan(fwd)
    assert plan_states(rev) == plan_states(fwd)[::-1]
    assert len(rev.steps) == len(fwd.steps)
    # Each reversed cup step moves the same leg as its forward step, back to its source.
    for r, f in zip(rev.steps, reversed(fwd.steps), strict=True):
        assert r.leg == f.leg and r.label == f"undo: {f.label}"
    # Twice reversed: the forward states again.
    assert plan_states(reversed_plan(rev)) == plan_states(fwd)
    assert wall_to_floor_plan(GEOM).steps == rev.steps


def test_wall_to_floor_plan_passes_every_check():
    """The same checks as the forward plan's (every sample of every step): four cups at
    least, every joint in range, every part clear of the planes it does not hold; the
    reversed cup paths are planned for their own direction."""
    r = check_plan(wall_to_floor_plan(GEOM), GEOM)
    assert r.ok, r.failures
    assert r.min_cups >= 4
    assert r.max_range_excess == 0.0
    assert r.min_clearance >= 0.0


def test_measured_plan_moves_the_start_by_the_measured_offset(obs_at):
    """8 mm lower on the wall (the body's sag) and turned by +0.01 rad: the plan starts
    8 mm nearer the floor, its wall azimuth 0.01 rad smaller (a heading up the wall of
    pi/2 - azimuth), the cups at the nominal stance of that start (joints 0)."""
    d = TransitionDesign()
    pose = (STOP[0] + 0.01, STOP[1] - 0.008, STOP[2] + 0.01)
    plan = measured_plan(GEOM, d, pose, STOP)
    nominal = wall_to_floor_plan(GEOM, d)
    assert plan.start_pose[0] == pytest.approx(nominal.start_pose[0])
    assert plan.start_pose[1] == pytest.approx(nominal.start_pose[1] - 0.008, abs=1e-12)
    assert plan.wall_azimuth == pytest.approx(d.wall_azimuth - 0.01, abs=1e-12)
    c = CornerDescent(design=d)
    c.reset(obs_at(0.0, pose))  # no task: the stop is the measured pose itself
    assert c.transition.plan.start_pose == pytest.approx(nominal.start_pose)
    assert check_plan(plan, GEOM).ok


def test_descent_plays_the_plan_then_asks_for_the_floor_frame(obs_at):
    c = make()
    assert c.timing.press == DESCENT_PRESS
    c.reset(obs_at(0.0, STOP))
    a = c.act(obs_at(0.0, STOP))
    np.testing.assert_allclose(a.q, 0.0, atol=1e-9)  # the wall stance, every joint 0
    assert "support_plane" not in a.diagnostics
    mid = c.transition.duration / 2
    a = c.act(obs_at(mid, STOP))
    q, s, _ = c.transition.targets(mid)
    np.testing.assert_allclose(a.q, q)
    np.testing.assert_allclose(a.suction, s)
    # After the transition and the hold: the floor's nominal stance, six cups on, and
    # the request to measure in the floor's frame, then kept.
    for t in (c.switch_time, c.switch_time + 5.0):
        a = c.act(obs_at(t, STOP))
        assert a.diagnostics["support_plane"] == "floor"
        np.testing.assert_allclose(a.q, 0.0, atol=1e-9)
        np.testing.assert_allclose(a.suction, 1.0)
    assert c.t_switch == pytest.approx(c.switch_time)
    assert c.transition.surface_of_cups(c.transition.duration) == ("floor",) * 6
