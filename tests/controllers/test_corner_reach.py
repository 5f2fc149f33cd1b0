"""Cup-on-a-plane IK, the corner reach checks and the floor-to-wall plan, against
forward kinematics and closed-form geometry."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from controllers.corner_plan import (
    Foothold,
    PlanStep,
    TransitionDesign,
    check_plan,
    floor_to_wall_plan,
)
from controllers.cup_ik import cup_axis_in_body, cup_ik, leg_points_in_body
from controllers.geometry import RobotGeometry
from controllers.ik import KinematicsError, leg_ik
from controllers.reach import (
    CornerClearance,
    CornerPose,
    ReachError,
    aligned_yaw,
    body_axes,
    body_clearance,
    foothold,
    hip_lateral,
    leg_hold,
    leg_reach,
    part_clearance,
)

GEOM = RobotGeometry.from_params()
LO, HI = GEOM.joint_bounds
RNG = np.random.default_rng(16)


def random_q(n):
    return RNG.uniform(LO, HI, (n, 4))


# ---- cup_ik ------------------------------------------------------------------------


@pytest.mark.parametrize("leg", range(6))
def test_cup_ik_inverts_forward_kinematics(leg):
    """FK of random in-range joints, then cup_ik of the foot and the cup's own normal,
    gives the joints back (feet in front of the joint-1 axis, the solver's branch)."""
    q = random_q(2000)
    rho, _ = GEOM.leg_plane_fk(q)
    q = q[rho > 0.01]
    pts = leg_points_in_body(q, leg, GEOM)
    full = np.zeros((len(q), 6, 4))
    full[:, leg] = q
    np.testing.assert_allclose(pts[:, 4], GEOM.foot_in_body(full)[:, leg], atol=1e-12)
    r = cup_ik(pts[:, 4], -cup_axis_in_body(q, leg, GEOM), leg, GEOM)
    np.testing.assert_allclose(r.q, q, atol=1e-9)
    assert (r.reach_excess == 0).all() and (r.tilt < 1e-9).all() and r.ok().all()


def test_cup_ik_with_the_body_normal_is_leg_ik():
    feet = GEOM.nominal_foot_in_body + RNG.uniform(-0.05, 0.05, (300, 6, 3))
    ref = leg_ik(feet, GEOM)
    for leg in range(6):
        r = cup_ik(feet[:, leg], np.array([0.0, 0.0, 1.0]), leg, GEOM)
        np.testing.assert_allclose(r.q, ref.q[:, leg], atol=1e-12)


def test_cup_ik_tilt_is_the_out_of_plane_angle():
    """A normal turned by gamma about the leg's radial axis leaves the cup gamma off flat
    (joints 2-4 only turn the cup in the leg plane)."""
    gamma = np.radians([0.0, 3.0, 10.0, 40.0])
    normal = np.stack([0 * gamma, -np.sin(gamma), np.cos(gamma)], -1)  # leg 1: radial = x
    foot = np.broadcast_to(GEOM.nominal_foot_in_body[0], normal.shape)
    r = cup_ik(foot, normal, 0, GEOM)
    np.testing.assert_allclose(r.tilt, gamma, atol=1e-12)
    assert r.ok().tolist() == [True, False, False, False]


def test_cup_ik_rejects_bad_input():
    with pytest.raises(KinematicsError, match="leg 6"):
        cup_ik(np.zeros(3), np.array([0, 0, 1.0]), 6, GEOM)
    with pytest.raises(KinematicsError, match="zero"):
        cup_ik(np.zeros(3), np.zeros(3), 0, GEOM)
    with pytest.raises(KinematicsError, match="non-finite"):
        cup_ik(np.array([np.nan, 0, 0]), np.array([0, 0, 1.0]), 0, GEOM)


# ---- corner frame and aligned legs ---------------------------------------------------


def test_body_axes_are_a_rotation_with_the_documented_limits():
    for pitch in np.radians([0.0, 23.0, 45.0, 90.0]):
        for az in (0.0, math.pi / 6, 1.0):
            rot = body_axes(pitch, az)
            np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
            assert np.linalg.det(rot) == pytest.approx(1.0)
            # The wall's direction (-x, tilting up) lies at azimuth az in the body plane.
            towards = np.array([-math.cos(pitch), 0.0, math.sin(pitch)])
            np.testing.assert_allclose(rot.T @ towards, [math.cos(az), math.sin(az), 0], atol=1e-12)
    np.testing.assert_allclose(body_axes(0.0, 0.0)[:, 2], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(body_axes(math.pi / 2, 0.0)[:, 2], [1, 0, 0], atol=1e-12)


def test_aligned_yaw_closed_form():
    """The leg turns parallel to the xz plane when alpha_j + q1 = az (mod pi)."""
    third = math.pi / 3
    got = [aligned_yaw(j, math.pi / 6, GEOM) for j in range(1, 7)]
    want = [math.pi / 6, -math.pi / 6, None, math.pi / 6, -math.pi / 6, None]
    for g, w in zip(got, want, strict=True):
        assert (g is None and w is None) or g == pytest.approx(w, abs=1e-12)
    got0 = [aligned_yaw(j, 0.0, GEOM) for j in range(1, 7)]
    want0 = [0.0, -third, third, 0.0, -third, third]  # four of them on joint 1's limits
    np.testing.assert_allclose(got0, want0, atol=1e-9)
    for j in range(1, 7):
        # Hip y = -R sin(alpha_j - az): the lateral offset of the leg plane.
        a = GEOM.alpha[j - 1] - math.pi / 6
        assert hip_lateral(j, math.pi / 6, GEOM) == pytest.approx(-GEOM.body_radius * math.sin(a))
    with pytest.raises(ReachError, match="1..6"):
        aligned_yaw(0, 0.0, GEOM)


# ---- clearance ---------------------------------------------------------------------


def test_part_clearance_of_the_nominal_leg_closed_form():
    """All joints 0 on the floor at H = L3 + L4: the lowest part besides the cup face is
    the shank capsule's end, L4 - shank_length above the floor less its radius."""
    c = CornerClearance()
    pose = CornerPose(2.0, GEOM.height, 0.0, 0.0)
    gap = part_clearance(np.zeros(4), 1, pose, GEOM, c, held="floor")
    want = GEOM.l4 - c.shank_length - c.shank_radius - c.margin
    assert float(gap) == pytest.approx(want, abs=1e-12)
    # Not held, the cup face itself touches the floor: the rim is at 0.
    assert float(part_clearance(np.zeros(4), 1, pose, GEOM, c)) == pytest.approx(-c.margin)


def test_body_clearance_closed_form():
    """A disc of radius R and half thickness t tilted by pitch to a plane reaches
    R sin(angle) + t cos(angle) towards it."""
    c = CornerClearance()
    for deg, dist, height in ((0.0, 1.0, 0.2), (45.0, 0.4, 0.4), (90.0, 0.25, 2.0)):
        p = math.radians(deg)
        pose = CornerPose(dist, height, p, math.pi / 6)
        floor_gap = height - GEOM.body_radius * math.sin(p) - c.body_half_thickness * math.cos(p)
        wall_gap = dist - GEOM.body_radius * math.cos(p) - c.body_half_thickness * math.sin(p)
        want = min(floor_gap, wall_gap) - c.margin
        assert float(body_clearance(pose, GEOM, c)) == pytest.approx(want, abs=1e-12)


# ---- leg_hold ------------------------------------------------------------------------


def wall_hold_case(q):
    """Leg 1 at joints q (q1 = 0, cup horizontal) on a pitch-0 body with wall azimuth 0:
    the wall placed at the cup face, the floor far below."""
    pts = leg_points_in_body(q, 0, GEOM)
    foot = pts[4]
    pose = CornerPose(distance=float(foot[0]), height=1.0, pitch=0.0, wall_azimuth=0.0)
    return pose, np.array([0.0, 0.0, 1.0 + foot[2]])


def test_leg_hold_finds_the_joints_that_put_the_cup_on_the_wall():
    q = np.array([0.0, 0.4, 0.3, math.pi / 2 - 0.7])  # phi4 = pi/2: cup faces the wall
    pose, foot = wall_hold_case(q)
    h = leg_hold(1, "wall", foot, pose, GEOM)
    assert bool(h.ok)
    np.testing.assert_allclose(h.q, q, atol=1e-9)
    # The floor is 1 m below: leg 1 cannot hold a flat cup there.
    assert not bool(leg_hold(1, "floor", foot * [1, 1, 0], pose, GEOM).ok)


def test_leg_hold_refuses_each_failure():
    q = np.array([0.0, 0.4, 0.3, math.pi / 2 - 0.7])
    pose, foot = wall_hold_case(q)
    # 1 m up the wall: out of reach.
    h = leg_hold(1, "wall", foot + [0, 0, 1.0], pose, GEOM)
    assert not h.reached and not h.ok
    # Leg 2 (joint 1 aligned only at its limit, hip 0.156 m aside) aimed at leg 1's
    # foothold: the leg plane misses the wall's normal, the cup cannot be flat.
    h2 = leg_hold(2, "wall", foot, pose, GEOM)
    assert not h2.flat and not h2.ok
    # A body 2 cm above the floor: the shell touches it.
    low = dataclasses.replace(pose, height=0.02)
    h3 = leg_hold(1, "wall", foot * [1, 1, 0] + [0, 0, 0.1], low, GEOM)
    assert not h3.clear
    # A cup on the wall whose rim dips within margin of the floor (centre 30 mm up,
    # radius 35 mm): refused, so that it holds only the wall.
    foot_z_in_body = foot[2] - pose.height
    for up, clear in ((0.03, False), (0.045, True)):  # rim 5 mm below / 10 mm above
        near = dataclasses.replace(pose, height=up - foot_z_in_body)
        h4 = leg_hold(1, "wall", np.array([0.0, 0.0, up]), near, GEOM)
        assert h4.reached and h4.flat and h4.in_range
        assert bool(h4.clear) is clear


def test_leg_reach_at_the_corner_pitch_is_only_the_aligned_legs():
    """At 45 deg pitch the floor and the wall are both tilted to the body: legs 3 and 6,
    whose joint 1 cannot turn them parallel to the xz plane, hold neither."""
    pose = CornerPose(0.5375, 0.5375, math.radians(45.0))
    for leg in (3, 6):
        for surface in ("floor", "wall"):
            assert leg_reach(leg, surface, pose, GEOM).s_range is None
    # The pose is symmetric about the bisector: a front leg's wall footholds are a rear
    # leg's floor footholds.
    front = leg_reach(1, "wall", pose, GEOM).s_range
    rear = leg_reach(4, "floor", pose, GEOM).s_range
    assert front is not None and front == pytest.approx(rear, abs=1e-9)


def test_leg_reach_rejects_unknown_surface():
    with pytest.raises(ReachError, match="floor or wall"):
        leg_reach(1, "ceiling", CornerPose(0.5, 0.3, 0.0), GEOM)
    with pytest.raises(ReachError, match="floor or wall"):
        foothold("roof", 0.1, 0.0)


# ---- the plan ------------------------------------------------------------------------


def test_floor_to_wall_plan_passes_every_check():
    plan = floor_to_wall_plan(GEOM)
    check = check_plan(plan, GEOM)
    assert check.ok, check.failures
    assert check.min_cups >= 3
    assert check.max_range_excess == 0.0
    assert check.min_clearance >= 0.0
    # It ends with all six cups on the wall and the body normal horizontal.
    holds = list(plan.start_holds)
    for step in plan.steps:
        if step.leg is not None:
            holds[step.leg - 1] = step.target
    assert all(h is not None and h.surface == "wall" for h in holds)
    assert plan.steps[-1].pose[2] == pytest.approx(math.pi / 2)
    assert all(h.surface == "floor" for h in plan.start_holds)
    # The body stands still while a cup moves.
    pose = plan.start_pose
    for step in plan.steps:
        if step.leg is not None:
            assert step.pose == pose
        pose = step.pose


def test_check_plan_catches_a_bad_design():
    # Footholds 15 cm higher up the wall than the pitch path can reach.
    bad = floor_to_wall_plan(GEOM, TransitionDesign(transfer_foothold=0.85))
    check = check_plan(bad, GEOM)
    assert not check.ok
    # The 45 deg keyframe 15 cm farther from both planes: joint 2 of a front leg is then
    # (0.51, 0.86) m from the edge, 0.39 m from its ankle's place (0.15, 0.70) m, beyond
    # the 0.31 m that links 2 and 3 reach with joint 3 at its 80 deg limit.
    d = TransitionDesign()
    path = list(d.pitch_path)
    th, x, z = path[4]
    path[4] = (th, x + 0.15, z + 0.15)
    check2 = check_plan(
        floor_to_wall_plan(GEOM, dataclasses.replace(d, pitch_path=tuple(path))), GEOM
    )
    # The moves to that keyframe and away from it fail, and no other step.
    assert [f.split(":")[0] for f in check2.failures] == ["body", "body"]
    assert "pitch 45" in check2.failures[0] and "pitch 60" in check2.failures[1]
    assert "unreached" in check2.failures[1]


def test_check_plan_counts_the_cups():
    """A body move with two cups lifted leaves four; lifting two more leaves two."""
    plan = floor_to_wall_plan(GEOM)
    pose = plan.start_pose
    air = [PlanStep(f"leg {j}: air", pose, j, None) for j in (1, 2, 3, 4)]
    move = PlanStep("body", (pose[0], pose[1] + 0.01, pose[2]))
    check = check_plan(dataclasses.replace(plan, steps=(*air, move)), GEOM)
    assert check.min_cups == 2
    assert any("2 cups hold" in f for f in check.failures)
    # A cup step onto a foothold the leg cannot hold flat is refused.
    far = PlanStep("leg 1: far", pose, 1, Foothold("wall", (0.0, 0.09, 1.5)))
    check3 = check_plan(dataclasses.replace(plan, steps=(far,)), GEOM)
    assert not check3.ok and "not held" in check3.failures[0]
