"""Reach at an outside edge (controllers/convex_reach.py): closed forms and FK."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.convex_reach import side_hold
from controllers.cup_ik import cup_axis_in_body, leg_points_in_body
from controllers.geometry import RobotGeometry
from controllers.reach import quarter_distance

GEOM = RobotGeometry.from_params()


def test_quarter_distance_closed_form():
    u = np.array([0.3, -0.2, 0.3, -0.1, -0.3])
    w = np.array([0.4, 0.5, -0.2, -0.3, -0.1])
    # corner region, above the top, beside the side, inside (nearest face), inside.
    np.testing.assert_allclose(quarter_distance(u, w), [0.5, 0.5, 0.3, -0.1, -0.1])


@pytest.mark.parametrize("depth", [0.04, 0.1, 0.3])
@pytest.mark.parametrize("distance", [0.1, 0.3, 0.5])
def test_flat_body_at_the_nominal_height_reaches_no_point_of_the_side(depth, distance):
    """Joint 2 lies in the hip plane, L3 + L4 = L2 + L3 (Table 1: both 0.31 m) above the
    top; a cup flat on the side has its ankle L4 beyond the face at the cup's depth, so
    farther than L2 + L3 from joint 2: unreachable."""
    assert GEOM.l3 + GEOM.l4 == pytest.approx(GEOM.l2 + GEOM.l3)
    r = side_hold(distance, GEOM.height, 0.0, depth, GEOM)
    assert not r.reached and not r.ok


def test_a_lowered_body_holds_the_side_and_fk_puts_the_cup_there():
    """Body 0.26 m from the edge, its centre 0.13 m over the top, the cup 0.06 m below the
    edge: held; the forward kinematics put the cup face on the side at that depth with
    its axis into the face (-u)."""
    distance, height, depth = 0.26, 0.13, 0.06
    r = side_hold(distance, height, 0.0, depth, GEOM)
    assert r.ok and r.gap >= 0.0
    foot = leg_points_in_body(r.q, 0, GEOM)[4]
    axis = cup_axis_in_body(r.q, 0, GEOM)
    # Body flat: body x = +u, body z = +w, centre at (-distance, height).
    np.testing.assert_allclose(
        [foot[0] - distance, foot[1], foot[2] + height], [0, 0, -depth], atol=1e-9
    )
    np.testing.assert_allclose(axis, [-1.0, 0.0, 0.0], atol=1e-9)


def test_pitch_turns_the_body_frame():
    """At pitch pi/2 the body stands on the side (body x = -w, down the side; body z =
    +u, out of it), its centre 0.31 m out of the face and 0.2 m below the edge: the cup
    0.4 m below the edge is 0.2 m ahead of the centre on the body's own support plane,
    an ordinary stance foot; FK puts it there with its axis into the face."""
    r = side_hold(-0.31, -0.2, math.pi / 2, 0.4, GEOM)
    assert r.reached and r.in_range
    foot = leg_points_in_body(r.q, 0, GEOM)[4]
    np.testing.assert_allclose(foot, [0.2, 0.0, -0.31], atol=1e-9)
    u = 0.31 + foot[2]
    w = -0.2 - foot[0]
    assert u == pytest.approx(0.0, abs=1e-9) and w == pytest.approx(-0.4, abs=1e-9)
    np.testing.assert_allclose(cup_axis_in_body(r.q, 0, GEOM), [0.0, 0.0, -1.0], atol=1e-9)
