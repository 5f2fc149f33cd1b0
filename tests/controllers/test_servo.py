"""The servo-speed bound of controllers/servo.py, checked against gaits run in real time.

The expectations come from :class:`controllers.gait.TripodGait` itself, stepped at the
period under test and differenced in seconds, not from the normalised-time evaluation
the module uses.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers.gait import TripodGait
from controllers.geometry import RobotGeometry
from controllers.planning import segment
from controllers.references import LineReference, RetimedReference
from controllers.servo import (
    ServoSpeeds,
    StrideGovernor,
    rate_coefficients,
    retime_for_servos,
    shortest_period,
)

GEOM = RobotGeometry.from_params()
SERVO = ServoSpeeds((3.0, 3.0, 3.0, 3.0), headroom=1.0)


def _peak_rates(u, period: float, n: int = 600) -> np.ndarray:
    """Largest |dq/dt| [rad/s] per joint kind of a gait run over one period of ``period`` s."""
    g = TripodGait(GEOM)
    g.start_period(0.0, period, np.zeros(3))
    t = np.linspace(0.0, period * (1 - 1e-9), n + 1)
    q = np.array([g.step(float(tt), u).q for tt in t])
    rate = np.abs(np.diff(q, axis=0)) / np.diff(t)[:, None, None]
    return rate.reshape(-1, 4).max(axis=0)


@pytest.mark.parametrize("u", [(0.0, 0.0, 0.0), (0.17, 0.0, 0.0), (0.12, 0.8, 0.25)])
def test_joint_rates_scale_with_one_over_the_period(u):
    k = rate_coefficients(GEOM, u)
    for period in (0.5, 2.0):
        np.testing.assert_allclose(_peak_rates(u, period), k / period, rtol=0.03, atol=1e-3)


def test_a_step_on_the_spot_still_moves_the_legs_for_the_lift():
    k = rate_coefficients(GEOM, (0.0, 0.0, 0.0))
    assert k[1] > 0.1 and k[2] > 0.1  # q2, q3 lift the foot
    assert k[0] == pytest.approx(0.0, abs=1e-9)  # no yaw without a stride


def test_at_the_shortest_period_the_fastest_joint_runs_at_the_servo_speed():
    u = (0.17, 0.3, 0.1)
    t_min = shortest_period(GEOM, u, SERVO)
    peak = _peak_rates(u, t_min)
    assert peak.max() == pytest.approx(3.0, rel=0.03)
    assert np.all(peak <= 3.0 * 1.03)
    assert _peak_rates(u, 0.9 * t_min).max() > 3.0 * 1.05  # shorter: too fast


def test_headroom_lengthens_the_period_by_its_inverse():
    u = (0.17, 0.0, 0.0)
    t = shortest_period(GEOM, u, SERVO)
    t_h = shortest_period(GEOM, u, ServoSpeeds(SERVO.speed, headroom=0.8))
    assert t_h == pytest.approx(t / 0.8, rel=1e-12)


def test_retimed_reference_follows_the_same_path_slower():
    base = LineReference(start=(0.0, 0.0), velocity=(1.0, 0.0), duration=2.0)
    r = RetimedReference(base, times=[0.0, 1.0, 5.0], base_times=[0.0, 1.0, 2.0])
    p, v = r.sample(np.array([0.5, 3.0, 5.0]))
    np.testing.assert_allclose(p[:, 0], [0.5, 1.5, 2.0])
    np.testing.assert_allclose(v[:2, 0], [1.0, 0.25])  # dtau/dt = 1, then 1/4
    assert r.t_end == 5.0


def test_a_too_fast_line_is_retimed_to_the_shortest_period():
    servo = ServoSpeeds(SERVO.speed, headroom=0.8)
    ref = LineReference(start=(0.0, 0.0), velocity=(1.0, 0.0), duration=3.0)
    seg = segment(ref, 0.17, dt=0.01)
    rt = retime_for_servos(seg, ref, GEOM, servo)
    assert rt.too_fast
    t_min = shortest_period(GEOM, (0.17, 0.0, 0.0), servo)
    full = np.asarray(rt.segmentation.periods)[:-1]  # the last period may be a remainder
    np.testing.assert_allclose(full, t_min, rtol=1e-6)
    # The key points are where they were, reached later.
    np.testing.assert_allclose(rt.segmentation.poses, seg.poses)
    np.testing.assert_allclose(rt.reference.pose(rt.segmentation.times), seg.poses, atol=1e-9)
    slow = LineReference(start=(0.0, 0.0), velocity=(0.02, 0.0), duration=30.0)
    seg_slow = segment(slow, 0.17, dt=0.01)
    assert not retime_for_servos(seg_slow, slow, GEOM, servo).too_fast


def test_the_governor_scales_a_long_stride_back_to_what_the_period_allows():
    gov = StrideGovernor(GEOM, SERVO)
    period = 1.0
    u = gov(np.array([0.3, 0.2, 0.0]), period)
    assert gov.scaled == 1
    assert u[1] == 0.2  # the direction is kept
    peak = _peak_rates((u[0], 0.0, 0.0), period)
    assert peak.max() == pytest.approx(3.0, rel=0.05)
    small = np.array([0.02, 0.0, 0.01])
    np.testing.assert_array_equal(gov(small, period), small)
    assert gov.scaled == 1


def test_the_turn_first_governor_keeps_the_turn_and_the_servo_bound():
    period = 1.0
    uniform = StrideGovernor(GEOM, SERVO)
    first = StrideGovernor(GEOM, SERVO, mode="turn_first")
    s_l, s_z = first.bounds(period)
    u = np.array([0.3, 0.2, -0.3 * s_z])  # too long, with a turn well inside the bound
    a, b = uniform(u, period), first(u, period)
    assert first.scaled == uniform.scaled == 1
    assert b[2] == u[2] and b[1] == u[1]  # the turn and the direction kept
    assert abs(a[2]) < abs(u[2])  # the uniform cut takes some of the turn
    # On the diamond's edge: |S_l| / S_l,max + |S_z| / S_z,max = 1.
    assert abs(b[0]) / s_l + abs(b[2]) / s_z == pytest.approx(1.0, abs=1e-12)
    # The gait run at that stride stays within the servos' speed (the diamond's affine
    # bound measured on the gait itself; 5 % for the sampled peak).
    assert _peak_rates(b, period).max() <= 3.0 * 1.05
    # A turn beyond the bound alone: the whole turn budget, no straight stride.
    c = first(np.array([0.1, 0.0, 2.0 * s_z]), period)
    np.testing.assert_allclose(c, [0.0, 0.0, s_z], atol=1e-15)
    with pytest.raises(ValueError, match="mode"):
        StrideGovernor(GEOM, SERVO, mode="sideways")
