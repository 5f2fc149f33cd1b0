"""The monitor's checks of one tick, on joints and contacts the tests make up.

Expectations come from the joint ranges read from ``models/welch/params.toml`` here and
from the legs' forward kinematics (``RobotGeometry.foot_in_body``), not from the monitor.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from controllers.geometry import RobotGeometry
from welch_sim.monitor import (
    LIMIT_TOLERANCE,
    Monitor,
    horizontal_stretch,
    limit_excess,
    speed_check,
)

REPO = Path(__file__).resolve().parents[2]
_JOINTS = tomllib.loads((REPO / "models" / "welch" / "params.toml").read_text())["joints"]
LO = np.array([_JOINTS[f"q{k}_range"][0] for k in range(1, 5)])
HI = np.array([_JOINTS[f"q{k}_range"][1] for k in range(1, 5)])
GEOM = RobotGeometry.from_params()
ON, OFF = np.ones(6), np.zeros(6)


def test_the_tolerance_is_one_milliradian():
    assert LIMIT_TOLERANCE == 1e-3


def test_violations_and_excess_over_every_step_of_a_tick():
    steps = np.zeros((5, 6, 4))
    steps[0, 1, 2] = HI[2] + 0.02  # counted
    steps[1, 1, 2] = HI[2] + 0.02  # the same joint one step later: counted again
    steps[2, 3, 0] = LO[0] - 0.05  # the largest excess, below a lower limit
    steps[3, 5, 3] = HI[3] + 0.0005  # within the tolerance: not a violation
    steps[3, 0, 1] = LO[1] - 0.0015  # just beyond it
    checks = Monitor(GEOM).check(steps, ON, None)
    assert checks.violations == 4
    assert checks.max_excess == pytest.approx(0.05, abs=1e-12)
    assert checks.detached == 0
    # Excess is its size, either side of the range; 0 inside.
    exc = limit_excess(steps, GEOM)
    assert exc.shape == steps.shape
    assert exc[2, 3, 0] == pytest.approx(0.05, abs=1e-12)
    assert exc[3, 5, 3] == pytest.approx(0.0005, abs=1e-12)
    assert np.count_nonzero(exc) == 5


def test_excess_within_the_tolerance_is_reported_but_not_counted():
    steps = np.zeros((5, 6, 4))
    steps[4, 2, 1] = HI[1] + 0.0009
    checks = Monitor(GEOM).check(steps, ON, None)
    assert checks.violations == 0
    assert checks.max_excess == pytest.approx(0.0009, abs=1e-12)
    inside = Monitor(GEOM).check(np.zeros((5, 6, 4)), ON, None)
    assert inside.violations == 0 and inside.max_excess == 0.0


def test_exactly_the_tolerance_over_a_limit_is_not_a_violation():
    """'Beyond' the tolerance: an excess of exactly 1 mrad is not counted (a range whose
    upper limit is 0, so that the excess is exactly the joint angle)."""
    geom = dataclasses.replace(GEOM, joint_upper=(0.0, 0.0, 0.0, 0.0))
    steps = np.zeros((5, 6, 4))
    steps[2, 3, 1] = 1e-3
    checks = Monitor(geom).check(steps, ON, None)
    assert checks.max_excess == 1e-3
    assert checks.violations == 0
    steps[2, 3, 1] = np.nextafter(1e-3, 1.0)
    assert Monitor(geom).check(steps, ON, None).violations == 1


def _stretch_by_fk(q):
    """Horizontal hip-to-foot distance with the cup perpendicular to the support (q4 set
    to -(q2 + q3), foot under the ankle), from the legs' forward kinematics."""
    q = np.array(q, dtype=float)
    q[..., 3] = -(q[..., 1] + q[..., 2])
    foot = GEOM.foot_in_body(q)
    rel = foot[..., :2] - GEOM.hip_in_body[:, :2]
    return np.linalg.norm(rel, axis=-1)


def test_horizontal_stretch_is_the_hip_to_ankle_distance_whatever_q4():
    rng = np.random.default_rng(11)
    q = rng.uniform(LO, HI, size=(7, 6, 4))
    q[..., 1] = rng.uniform(-0.8, 0.8, size=(7, 6))  # the foot in front of the joint-1 axis
    want = _stretch_by_fk(q)
    assert np.allclose(horizontal_stretch(q, GEOM), want, rtol=0.0, atol=1e-12)
    # The home posture: L1 + L2 (the femur horizontal, the tibia vertical).
    home = horizontal_stretch(np.zeros((6, 4)), GEOM)
    assert np.allclose(home, GEOM.l1 + GEOM.l2, rtol=0.0, atol=1e-12)


def test_max_stretch_is_the_largest_over_every_step_and_leg():
    steps = np.zeros((5, 6, 4))
    steps[1, 4, 2] = 0.6  # leg 5 stretched at step 1 only
    steps[3, 0, 2] = 0.3
    want = float(_stretch_by_fk(steps).max())
    assert want == pytest.approx(float(_stretch_by_fk(steps[1])[4]), abs=1e-12)
    assert want > GEOM.l1 + GEOM.l2 + 0.01
    checks = Monitor(GEOM).check(steps, ON, None)
    assert checks.max_stretch == pytest.approx(want, abs=1e-12)
    assert checks.violations == 0


def _contacts(*legs):
    c = np.zeros(6, dtype=bool)
    c[list(legs)] = True
    return c


def test_a_detachment_is_counted_once_per_event_and_only_while_held_on():
    mon = Monitor(GEOM)
    q = np.zeros((1, 6, 4))
    all_legs = range(6)
    seq = [
        # (suction, contacts, legs (1..6) whose cups are lost)
        (ON, _contacts(*all_legs), ()),  # every cup on and touching
        (ON, _contacts(1, 2, 3, 4, 5), (1,)),  # cup 1 lost contact while on
        (ON, _contacts(1, 2, 3, 4, 5), ()),  # the same event: not counted again
        (ON, _contacts(*all_legs), ()),  # touching again
        (ON, _contacts(0, 1, 2, 3, 4), (6,)),  # cup 6 lost
        (OFF, _contacts(), ()),  # commanded off: lifting a cup is no detachment
        (ON, _contacts(), ()),  # on but never touched since: not attached yet
        (ON, _contacts(2), ()),  # cup 3 touches
        (ON, _contacts(), (3,)),  # and is lost
    ]
    for k, (suction, contacts, legs) in enumerate(seq):
        checks = mon.check(q, suction, contacts)
        assert checks.detached == len(legs), k
        assert checks.detached_legs == legs, k


def test_detachment_needs_the_command_above_one_half_and_resets_with_the_monitor():
    mon = Monitor(GEOM)
    q = np.zeros((1, 6, 4))
    half = np.full(6, 0.5)
    assert mon.check(q, half, _contacts(0)).detached == 0
    assert mon.check(q, half, _contacts()).detached == 0  # 0.5 is off
    on = np.full(6, 0.51)
    assert mon.check(q, on, _contacts(0, 1)).detached == 0
    assert mon.check(q, on, _contacts(1)).detached == 1
    # Cup 2 touched while on; a reset (a new run) forgets it.
    mon.reset()
    assert mon.check(q, on, _contacts()).detached == 0
    # Without a contact model (the kinematic plant) there are no detachments.
    mon = Monitor(GEOM)
    assert mon.check(q, ON, None).detached == 0
    assert mon.check(q, ON, None).detached == 0


def test_several_cups_lost_in_one_tick_count_each():
    mon = Monitor(GEOM)
    q = np.zeros((1, 6, 4))
    mon.check(q, ON, _contacts(*range(6)))
    checks = mon.check(q, ON, _contacts(1, 3, 5))
    assert checks.detached == 3 and checks.detached_legs == (1, 3, 5)
    # A cup switched off in the tick it loses contact is not a detachment.
    mon = Monitor(GEOM)
    mon.check(q, ON, _contacts(*range(6)))
    partly = ON.copy()
    partly[[0, 2]] = 0.0
    assert mon.check(q, partly, _contacts(1, 3, 4, 5)).detached == 0


def test_limit_excess_is_the_size_of_the_iks_signed_excess_bit_for_bit():
    """The monitor's excess is |controllers.ik.joint_range_excess|, exactly, on joints in
    range, on either side of it and far out."""
    from controllers.ik import joint_range_excess

    q = np.random.default_rng(3).uniform(-3.0, 3.0, size=(50, 6, 4))
    assert np.array_equal(limit_excess(q, GEOM), np.abs(joint_range_excess(q, GEOM)))


def test_the_counts_equal_the_iks_excess_counted_element_by_element():
    """Random ticks of every kind (all inside, a few over the tolerance, many far out, one
    joint NaN) and of the kinematic plant's one-step shape: violations are the joint-steps
    whose |controllers.ik.joint_range_excess| exceeds the tolerance, max_excess its largest
    value (NaN where a joint is NaN), whatever shortcut the monitor takes."""
    from controllers.ik import joint_range_excess

    rng = np.random.default_rng(11)
    mid, half = (LO + HI) / 2.0, (HI - LO) / 2.0
    ticks = [
        mid + half * rng.uniform(-0.9, 0.9, size=(5, 6, 4)),  # all inside
        mid + half * rng.uniform(-1.05, 1.05, size=(5, 6, 4)),  # a few just over
        rng.uniform(-3.0, 3.0, size=(5, 6, 4)),  # many far out
        mid + half * rng.uniform(-0.9, 0.9, size=(1, 6, 4)),  # the kinematic plant's shape
    ]
    nan_tick = rng.uniform(-3.0, 3.0, size=(5, 6, 4))
    nan_tick[2, 4, 1] = np.nan
    ticks.append(nan_tick)
    mon = Monitor(GEOM)
    for q in ticks:
        exc = np.abs(joint_range_excess(q, GEOM))
        checks = mon.check(q, ON, None)
        want = sum(1 for e in exc.ravel() if e > LIMIT_TOLERANCE)  # NaN > tol is False
        assert checks.violations == want
        if np.isnan(exc).any():
            assert math.isnan(checks.max_excess)
        else:
            assert checks.max_excess == max(0.0, max(exc.ravel()))
    assert [mon.check(q, ON, None).violations > 0 for q in ticks[:3]] == [False, True, True]


_ACT = tomllib.loads((REPO / "models" / "welch" / "params.toml").read_text())["actuator"]
NO_LOAD = np.array([_ACT["no_load_speed"]] * 3 + [_ACT["cup_no_load_speed"]])


def test_speed_check_counts_the_fast_joints_beside_a_nan_rate():
    """A NaN rate (a broken measurement) makes the largest ratio NaN; the joints over
    their speed in the same tick are still counted, one by one; speeds given already
    broadcast to the rates' shape count the same."""
    qd = np.zeros((5, 6, 4))
    qd[1, 2, 0] = np.nan
    qd[3, 4, 1] = 1.5 * NO_LOAD[1]
    qd[4, 0, 3] = -3.0 * NO_LOAD[3]
    for speeds in (NO_LOAD, np.broadcast_to(NO_LOAD, qd.shape)):
        c = speed_check(qd, speeds)
        assert c.over == 2
        assert math.isnan(c.max_ratio)
    slow = speed_check(0.5 * np.broadcast_to(NO_LOAD, (5, 6, 4)), NO_LOAD)
    assert slow.over == 0 and slow.max_ratio == 0.5
    qd[1, 2, 0] = 0.0
    assert speed_check(qd, NO_LOAD).max_ratio == 3.0
