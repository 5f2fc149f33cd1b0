"""Leg inverse kinematics against forward kinematics and the closed-form leg geometry."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from controllers.geometry import TRIPOD_A, RobotGeometry
from controllers.ik import KinematicsError, clamp_to_limits, joint_range_excess, leg_ik
from controllers.limb import LimbBounds, stretch_yaw

REPO = Path(__file__).resolve().parents[2]
GEOM = RobotGeometry.from_params()
LO = np.asarray(GEOM.joint_lower)
HI = np.asarray(GEOM.joint_upper)


def ankle_distance(feet):
    """Joint 2 -> ankle distance written from the leg's layout (not from the solver).

    Joint 2 is L1 from the joint-1 axis towards the foot, in the hip plane; with the cup
    perpendicular to the support the ankle is L4 straight above the foot.
    """
    rel = feet[..., :2] - GEOM.hip_in_body[:, :2]
    horiz = np.linalg.norm(rel, axis=-1)
    unit = rel / np.maximum(horiz, 1e-300)[..., None]
    joint2 = GEOM.hip_in_body[:, :2] + GEOM.l1 * unit
    ankle_xy = feet[..., :2]
    ankle_z = feet[..., 2] + GEOM.l4
    return np.hypot(np.linalg.norm(ankle_xy - joint2, axis=-1), ankle_z), horiz


feet_offsets = hnp.arrays(
    np.float64, (6, 3), elements=st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
)


def offsets_to_feet(off):
    """Map [-1, 1]^3 per leg to a box around each leg's hip covering its whole reach."""
    return GEOM.hip_in_body + off * np.array([0.5, 0.5, 0.45]) + np.array([0.0, 0.0, -0.15])


@settings(max_examples=200, deadline=None)
@given(feet_offsets)
def test_fk_of_ik_is_identity_for_reachable_feet(off):
    feet = offsets_to_feet(off)
    d, horiz = ankle_distance(feet)
    assume(np.all(horiz > 1e-3))
    d_lo, d_hi = abs(GEOM.l2 - GEOM.l3), GEOM.l2 + GEOM.l3
    expect_reach = (d >= d_lo + 1e-9) & (d <= d_hi - 1e-9)
    res = leg_ik(feet, GEOM)
    assert np.all(np.isfinite(res.q))
    near_edge = (np.abs(d - d_lo) < 1e-9) | (np.abs(d - d_hi) < 1e-9)
    assert np.array_equal(res.reachable[~near_edge], expect_reach[~near_edge])
    fk = GEOM.foot_in_body(res.q)
    err = np.linalg.norm(fk - feet, axis=-1)
    assert np.all(err[expect_reach] < 1e-9)
    # Cup perpendicular to the support: phi4 = q2 + q3 + q4 = 0.
    assert np.allclose(res.q[:, 1] + res.q[:, 2] + res.q[:, 3], 0.0, atol=1e-12)
    # Unreachable legs reach the closest point: the miss is exactly the excess over the
    # reach interval of the ankle distance, and the reported excess says so.
    excess = np.maximum(d - d_hi, 0.0) + np.maximum(d_lo - d, 0.0)
    assert np.allclose(res.reach_excess, excess, atol=1e-9)
    assert np.allclose(err, excess, atol=1e-9)


q_in_range = st.tuples(st.floats(LO[0], HI[0]), st.floats(LO[1], HI[1]), st.floats(LO[2], HI[2]))


@settings(max_examples=200, deadline=None)
@given(st.lists(q_in_range, min_size=6, max_size=6))
def test_ik_of_fk_is_identity_for_in_range_q(rows):
    q = np.zeros((6, 4))
    q[:, :3] = np.asarray(rows)
    q[:, 3] = -(q[:, 1] + q[:, 2])
    assume(np.all((q[:, 3] >= LO[3]) & (q[:, 3] <= HI[3])))
    rho, _ = GEOM.leg_plane_fk(q)
    # The solver's branch keeps the foot in front of the joint-1 axis (rho > 0).
    assume(np.all(rho > 1e-3))
    res = leg_ik(GEOM.foot_in_body(q), GEOM)
    assert np.all(res.reachable)
    # In range up to round-off (q may sit exactly on a limit).
    assert np.all(np.abs(res.range_excess) <= 1e-12)
    assert np.allclose(res.q, q, atol=1e-9, rtol=0.0)


def test_foot_behind_the_joint1_axis_is_reported_not_flipped():
    # q2 = -pi/2, q3 = -pi/4: link 3 points back under the body, rho < 0.
    q = np.zeros((6, 4))
    q[:, 1], q[:, 2] = -math.pi / 2, -math.pi / 4
    q[:, 3] = -(q[:, 1] + q[:, 2])
    rho, _ = GEOM.leg_plane_fk(q)
    assert np.all(rho < 0)
    feet = GEOM.foot_in_body(q)
    res = leg_ik(feet, GEOM)
    assert np.allclose(GEOM.foot_in_body(res.q), feet, atol=1e-9)
    assert np.allclose(np.abs(res.q[:, 0]), math.pi, atol=1e-9)
    assert not np.any(res.in_range)
    assert np.allclose(res.range_excess[:, 0] * np.sign(res.q[:, 0]), math.pi - HI[0])


def semi_period_feet_by_transforms(u):
    """Feet in the semi-period body frame {O_m} from the start/end frames (Eq. 6-7)."""
    s_l, psi, s_z = u
    p0 = GEOM.nominal_foot_in_body

    def place(x, y, th, pts):
        c, s = math.cos(th), math.sin(th)
        return np.stack([c * pts[:, 0] - s * pts[:, 1] + x, s * pts[:, 0] + c * pts[:, 1] + y], 1)

    def express(x, y, th, pts):
        c, s = math.cos(th), math.sin(th)
        dx, dy = pts[:, 0] - x, pts[:, 1] - y
        return np.stack([c * dx + s * dy, -s * dx + c * dy], 1)

    start = p0[:, :2]
    end = place(s_l * math.cos(psi), s_l * math.sin(psi), s_z, p0[:, :2])
    world = start.copy()
    world[list(TRIPOD_A)] = end[list(TRIPOD_A)]
    mid = express(s_l / 2 * math.cos(psi), s_l / 2 * math.sin(psi), s_z / 2, world)
    return np.concatenate([mid, p0[:, 2:]], axis=1)


BOUNDS = LimbBounds.from_geometry(GEOM)


def feasible(u):
    ls, q1 = stretch_yaw(np.asarray(u), GEOM)
    g = np.concatenate([ls, q1])
    return bool(np.all(g >= BOUNDS.lower) and np.all(g <= BOUNDS.upper))


strides = st.tuples(st.floats(0.0, 0.3), st.floats(-math.pi, math.pi), st.floats(-0.8, 0.8))


@settings(max_examples=150, deadline=None)
@given(strides)
def test_stretch_from_ik_matches_eq9_at_the_semi_period(u):
    assume(feasible(u))
    feet = semi_period_feet_by_transforms(u)
    res = leg_ik(feet, GEOM)
    assert np.all(res.reachable) and np.all(res.in_range)
    rho, z = GEOM.leg_plane_fk(res.q)  # horizontal stretch of the IK solution (FK)
    ls, q1 = stretch_yaw(np.asarray(u), GEOM)
    assert np.allclose(rho, ls, atol=1e-9, rtol=0.0)
    assert np.allclose(res.q[:, 0], q1, atol=1e-9, rtol=0.0)
    assert np.allclose(z, -GEOM.height, atol=1e-9)


def test_stretch_bound_is_the_knee_limit_at_nominal_height():
    smax = GEOM.s_hor_max
    ls = np.concatenate(
        [np.linspace(0.0, 0.37, 3001), smax + np.array([-1e-8, -2e-9, 0.0, 2e-9, 1e-8])]
    )
    rng = np.random.default_rng(7)
    yaw = rng.uniform(LO[0], HI[0], size=(ls.size, 6))
    bearing = GEOM.alpha + yaw
    feet = np.empty((ls.size, 6, 3))
    feet[..., 0] = GEOM.hip_in_body[:, 0] + ls[:, None] * np.cos(bearing)
    feet[..., 1] = GEOM.hip_in_body[:, 1] + ls[:, None] * np.sin(bearing)
    feet[..., 2] = -GEOM.height
    res = leg_ik(feet, GEOM)
    q3 = res.q[..., 2]
    q3max = 4.0 * math.pi / 9.0
    assert GEOM.joint_upper[2] == pytest.approx(q3max, abs=1e-15)
    ls_b = np.broadcast_to(ls[:, None], q3.shape)
    clear = np.abs(ls_b - smax) > 1e-9
    assert np.array_equal((ls_b <= smax)[clear], (q3 <= q3max)[clear])
    at_bound = ls_b == smax
    assert np.all(np.abs(q3[at_bound] - q3max) <= 1e-9)
    has_bearing = ls_b > 1e-6
    assert np.allclose(res.q[..., 0][has_bearing], yaw[has_bearing], atol=1e-9)


def test_unreachable_and_out_of_range_are_reported_finite():
    feet = GEOM.nominal_foot_in_body.copy()
    hip = GEOM.hip_in_body
    a = GEOM.alpha
    feet[0] = hip[0] + np.array([1.0 * math.cos(a[0]), 1.0 * math.sin(a[0]), -GEOM.height])
    # Leg 2: ankle exactly at joint 2 (d = 0 < |L2 - L3|).
    feet[1] = hip[1] + np.array([GEOM.l1 * math.cos(a[1]), GEOM.l1 * math.sin(a[1]), -GEOM.l4])
    # Leg 3: nominal stretch but 1.5 rad round from the radial direction.
    b = a[2] + 1.5
    r = GEOM.nominal_stretch
    feet[2] = hip[2] + np.array([r * math.cos(b), r * math.sin(b), -GEOM.height])
    res = leg_ik(feet, GEOM)
    assert np.all(np.isfinite(res.q))
    assert list(res.reachable) == [False, False, True, True, True, True]
    d1 = math.hypot(1.0 - GEOM.l1, GEOM.height - GEOM.l4)
    assert res.reach_excess[0] == pytest.approx(d1 - GEOM.l2 - GEOM.l3, abs=1e-12)
    assert res.reach_excess[1] == pytest.approx(abs(GEOM.l2 - GEOM.l3), abs=1e-12)
    # Beyond reach the leg is straight towards the target: sin q3 clipped to 1.
    assert res.q[0, 2] == pytest.approx(math.pi / 2, abs=1e-7)
    assert res.q[2, 0] == pytest.approx(1.5, abs=1e-12)  # reported, not wrapped into range
    assert not res.in_range[2]
    assert res.range_excess[2, 0] == pytest.approx(1.5 - HI[0], abs=1e-12)
    assert np.all(res.range_excess[2, 1:] == 0.0)
    assert np.all(res.in_range[3:]) and np.all(res.reach_excess[2:] == 0.0)


def test_clamp_counts_every_clamped_joint():
    rng = np.random.default_rng(3)
    q = rng.uniform(LO, HI, size=(5, 6, 4))
    q[0, 1, 2] = HI[2] + 0.1
    q[2, 4, 0] = LO[0] - 0.3
    q[4, 5, 3] = HI[3] + 1e-6
    qc, n = clamp_to_limits(q, GEOM)
    assert n == 3
    assert qc[0, 1, 2] == HI[2] and qc[2, 4, 0] == LO[0] and qc[4, 5, 3] == HI[3]
    moved = qc != q
    assert moved.sum() == 3
    assert np.all((qc >= LO) & (qc <= HI))
    assert clamp_to_limits(qc, GEOM)[1] == 0


# Every joint 0.01 rad inside and outside each of its limits, with the ranges read from
# the parameter file here (not through the geometry under test). A leg configuration
# with the cup perpendicular to the support (q4 = -(q2 + q3)), so that the IK gives the
# same joints back from the feet; the other joints well inside their ranges.
_RANGES = tomllib.loads((REPO / "models" / "welch" / "params.toml").read_text())["joints"]
P_LO = np.array([_RANGES[f"q{k}_range"][0] for k in range(1, 5)])
P_HI = np.array([_RANGES[f"q{k}_range"][1] for k in range(1, 5)])
EDGE = 0.01


def _leg_at_edge(k: int, side: str, outside: bool) -> np.ndarray:
    sign = 1.0 if side == "upper" else -1.0
    value = (P_HI[k] if side == "upper" else P_LO[k]) + sign * (EDGE if outside else -EDGE)
    q = np.zeros(4)
    q[k] = value
    if k == 1:  # q2 near +-pi/2: q3 keeps q4 inside its range and the foot in front
        q[2] = -0.5 if side == "upper" else 1.3
    if k == 3:  # q4 near +-pi/2: q2 + q3 = -q4
        q[1], q[2] = -sign * 1.0, -sign * (abs(value) - 1.0)
    if k != 3:
        q[3] = -(q[1] + q[2])
    return q


@pytest.mark.parametrize("outside", [True, False], ids=["outside", "inside"])
@pytest.mark.parametrize("side", ["lower", "upper"])
@pytest.mark.parametrize("k", range(4), ids=[f"q{k}" for k in range(1, 5)])
def test_every_joint_at_its_limits_plus_minus_0_01_rad(k, side, outside):
    leg = 4
    q = np.zeros((6, 4))
    q[leg] = _leg_at_edge(k, side, outside)
    assert q[leg].sum() == pytest.approx(q[leg, 0], abs=1e-12)  # cup perpendicular
    others = [i for i in range(4) if i != k]
    assert np.all((q[leg, others] > P_LO[others] + 0.05) & (q[leg, others] < P_HI[others] - 0.05))
    sign = 1.0 if side == "upper" else -1.0
    want = np.zeros((6, 4))
    if outside:
        want[leg, k] = sign * EDGE
    # The range check itself.
    assert np.allclose(joint_range_excess(q, GEOM), want, rtol=0.0, atol=1e-12)
    # The IK flags the leg it solves back from the feet of these joints.
    rho, _ = GEOM.leg_plane_fk(q)
    assert rho[leg] > 1e-3  # the solver's branch (foot in front of the joint-1 axis)
    res = leg_ik(GEOM.foot_in_body(q), GEOM)
    assert np.allclose(res.q, q, rtol=0.0, atol=1e-9)
    assert res.in_range.tolist() == [True] * leg + [not outside] + [True] * (5 - leg)
    assert np.allclose(res.range_excess, want, rtol=0.0, atol=1e-9)
    # The safety layer moves exactly that joint, onto the limit.
    qc, n = clamp_to_limits(q, GEOM)
    assert n == int(outside)
    limit = P_HI[k] if side == "upper" else P_LO[k]
    assert qc[leg, k] == (limit if outside else q[leg, k])
    assert np.array_equal(np.delete(qc.ravel(), leg * 4 + k), np.delete(q.ravel(), leg * 4 + k))


def test_vectorised_over_time_equals_per_slice():
    rng = np.random.default_rng(5)
    feet = GEOM.nominal_foot_in_body + rng.normal(scale=0.05, size=(4, 7, 6, 3))
    res = leg_ik(feet, GEOM)
    assert res.q.shape == (4, 7, 6, 4) and res.reachable.shape == (4, 7, 6)
    one = leg_ik(feet[2, 3], GEOM)
    assert np.array_equal(res.q[2, 3], one.q)
    assert np.array_equal(res.in_range[2, 3], one.in_range)


def test_bad_input_raises():
    with pytest.raises(KinematicsError) as err:
        leg_ik(np.zeros((5, 3)), GEOM)
    assert str(err.value) == "controllers/ik.py: foot_in_body has shape (5, 3), allowed (..., 6, 3)"
    for bad in (np.nan, np.inf, -np.inf):
        feet = GEOM.nominal_foot_in_body.copy()
        feet[3, 1] = bad
        with pytest.raises(KinematicsError) as err:
            leg_ik(feet, GEOM)
        assert str(err.value) == "controllers/ik.py: foot_in_body holds non-finite values"


def test_single_precision_targets_are_solved_in_double_precision():
    """float32 targets (e.g. from a learned policy) give the IK of their float64 values."""
    rng = np.random.default_rng(3)
    feet = (GEOM.nominal_foot_in_body + rng.normal(scale=0.05, size=(4, 6, 3))).astype(np.float32)
    got = leg_ik(feet, GEOM)
    ref = leg_ik(feet.astype(np.float64), GEOM)
    for name in ("q", "reachable", "reach_excess", "in_range", "range_excess"):
        assert getattr(got, name).dtype == getattr(ref, name).dtype
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))


def test_joint_range_excess_is_the_signed_distance_to_the_range_to_the_bit():
    geom = RobotGeometry.from_params()
    lo, hi = geom.joint_bounds
    rng = np.random.default_rng(5)
    q = rng.uniform(-4.0, 4.0, size=(2000, 6, 4))
    q[:50], q[50:100], q[100:150] = lo, hi, -0.0  # on the limits, a signed zero
    q[150:200], q[200:250] = np.nextafter(hi, 9.0), np.nextafter(lo, -9.0)
    # positive above the upper limit, negative below the lower one, zero inside
    want = np.maximum(q - hi, 0.0) + np.minimum(q - lo, 0.0)
    assert joint_range_excess(q, geom).tobytes() == want.tobytes()
