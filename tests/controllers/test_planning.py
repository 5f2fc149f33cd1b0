"""Segmentation into stride periods (Eq. 17-18) and reference strides (Eq. 19-20)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.exceptions import TrajectoryError
from controllers.feasible import FeasibleRegion
from controllers.planning import segment
from controllers.references import CircleReference, LineReference, PaperReference


@pytest.fixture(scope="module")
def region():
    return FeasibleRegion.compute()


@pytest.fixture(scope="module")
def paper_seg(region):
    return segment(PaperReference(), region.mean_stride)


def dist(a, b):
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


def wrapped(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def walk(start, u):
    """Pose after a whole stride u from ``start`` (Eq. 1-2 at Gamma_B = 1), written out."""
    s_l, psi, s_z = u
    x, y, th = start
    return np.array([x + s_l * math.cos(th + psi), y + s_l * math.sin(th + psi), th + s_z])


def test_paper_segmentation_key_points_one_stride_apart(paper_seg, region):
    seg, L = paper_seg, region.mean_stride
    ref = PaperReference()
    n = seg.n_periods
    assert seg.times.shape == (n + 1,) and seg.poses.shape == (n + 1, 3)
    assert seg.periods.shape == (n,)
    steps = [dist(seg.poses[i], seg.poses[i + 1]) for i in range(n)]
    np.testing.assert_allclose(steps[:-1], L, atol=1e-9)
    assert 0.0 < steps[-1] <= L + 1e-9
    assert seg.periods.sum() == pytest.approx(50.0, abs=1e-9)
    assert np.all(seg.periods > 0.0)
    assert seg.times[0] == 0.0 and seg.times[-1] == 50.0
    np.testing.assert_allclose(seg.poses, ref.pose(seg.times), atol=1e-12)
    # chords are never longer than the arcs they span; this path curves gently
    t = np.linspace(0, 50, 50001)
    p = ref.pose(t)
    length = np.sum(np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1])))
    assert sum(steps) <= length + 1e-9
    assert sum(steps) >= 0.97 * length


def test_each_key_point_is_the_first_at_one_stride(paper_seg, region):
    seg, L = paper_seg, region.mean_stride
    ref = PaperReference()
    for i in range(seg.n_periods):
        t = np.linspace(seg.times[i], seg.times[i + 1], 400)[1:-1]
        p = ref.pose(t)
        d = np.hypot(p[:, 0] - seg.poses[i, 0], p[:, 1] - seg.poses[i, 1])
        assert np.all(d < L)
    # after the last full stride nothing is a stride away any more
    t = np.linspace(seg.times[-2], 50.0, 2000)
    p = ref.pose(t)
    assert np.all(np.hypot(p[:, 0] - seg.poses[-2, 0], p[:, 1] - seg.poses[-2, 1]) <= L + 1e-9)


def test_line_segmentation_matches_the_closed_form():
    speed, duration, L = 0.25, 10.0, 0.3
    seg = segment(LineReference([1.0, 2.0], [0.15, -0.2], duration=duration), L, dt=0.05)
    n_full = math.floor(speed * duration / L)
    assert seg.n_periods == n_full + 1
    np.testing.assert_allclose(seg.periods[:-1], L / speed, atol=1e-9)
    assert seg.periods[-1] == pytest.approx(duration - n_full * L / speed, abs=1e-9)


def test_circle_segmentation_matches_the_chord_angle():
    r, period, L = 1.0, 20.0, 0.2
    seg = segment(CircleReference([0, 0], r, period, 20.0, directed=True), L)
    t_chord = 2 * math.asin(L / (2 * r)) / (2 * math.pi / period)
    np.testing.assert_allclose(seg.periods[:-1], t_chord, atol=1e-9)
    # Eq. 19 on a circle: Psi = -(half the turn), S_z = the turn
    u = seg.common_stride(3)
    turn = 2 * math.asin(L / (2 * r))
    np.testing.assert_allclose(u, [L, turn / 2, turn], atol=1e-9)


def test_max_turn_limits_the_rotation_of_a_period():
    ref = CircleReference([0, 0], 0.3, 10.0, 10.0, directed=True)  # 0.63 rad/s, 0.19 m/s
    seg = segment(ref, 0.25, max_turn=0.2)
    for i in range(seg.n_periods - 1):
        u = seg.common_stride(i)
        assert abs(u[2]) == pytest.approx(0.2, abs=1e-9)
        assert u[0] < 0.25
    plain = segment(ref, 0.25)
    assert abs(plain.common_stride(0)[2]) > 0.2


def test_period_index_vectorised(paper_seg):
    seg = paper_seg
    t = np.array([[-1.0, 0.0, 0.3], [17.2, 49.99, 50.0]])
    idx = seg.period_index(t)
    assert idx.shape == t.shape
    for ti, ii in zip(t.ravel(), idx.ravel(), strict=True):
        expect = max(0, min(seg.n_periods - 1, sum(1 for k in seg.times if k <= ti) - 1))
        assert ii == expect
    assert seg.period_index(seg.times[5]) == 5


def test_common_stride_takes_p_i_to_p_next(paper_seg):
    seg = paper_seg
    for i in range(seg.n_periods):
        u = seg.common_stride(i)
        assert -math.pi <= u[1] < math.pi and -math.pi <= u[2] < math.pi
        end = walk(seg.poses[i], u)
        np.testing.assert_allclose(end[:2], seg.poses[i + 1, :2], atol=1e-12)
        assert wrapped(end[2] - seg.poses[i + 1, 2]) == pytest.approx(0.0, abs=1e-12)


def test_common_stride_index_checked(paper_seg):
    with pytest.raises(TrajectoryError, match="period index"):
        paper_seg.common_stride(paper_seg.n_periods)


def test_replanned_stride_follows_eq20_and_caps_the_length(paper_seg, region):
    seg, L = paper_seg, region.mean_stride
    rng = np.random.default_rng(5)
    for _ in range(50):
        i = int(rng.integers(seg.n_periods))
        actual = seg.poses[i] + np.array([*rng.normal(0, 0.3, 2), rng.normal(0, 2.0)])
        u = seg.replanned_stride(i, actual, L)
        target = seg.poses[i + 1]
        psi = math.atan2(target[1] - actual[1], target[0] - actual[0]) - actual[2]
        assert u[1] == pytest.approx(wrapped(psi), abs=1e-12)
        assert u[2] == pytest.approx(wrapped(target[2] - actual[2]), abs=1e-12)
        assert -math.pi <= u[1] < math.pi and -math.pi <= u[2] < math.pi
        assert u[0] == pytest.approx(min(dist(target, actual), L), abs=1e-12)
        if dist(target, actual) <= L:  # within reach: the stride lands on the key point
            end = walk(actual, u)
            np.testing.assert_allclose(end[:2], target[:2], atol=1e-12)
            assert wrapped(end[2] - target[2]) == pytest.approx(0.0, abs=1e-12)
        u_f = seg.replanned_stride(i, actual, L, region=region)
        lo, hi = region.sz_range
        cap = float(region.s_l_max(u_f[1], min(max(u_f[2], lo), hi)))
        assert u_f[0] == pytest.approx(min(dist(target, actual), cap), abs=1e-12)
        np.testing.assert_allclose(u_f[1:], u[1:])


def _execute(seg, region, z0, use_region):
    """Walk every period with its replanned stride made feasible (no MPC); key-point errors."""
    z = np.asarray(z0, float)
    errs = []
    for i in range(seg.n_periods):
        u = seg.replanned_stride(i, z, seg.stride_length, region=region if use_region else None)
        u[2] = min(max(u[2], region.sz_range[0]), region.sz_range[1])
        u[0] = min(u[0], float(region.s_l_max(u[1], u[2], exact=True)))
        z = walk(z, u)
        errs.append(dist(z, seg.poses[i + 1]))
    return np.array(errs)


def test_replanning_from_the_paper_start_pose_converges(paper_seg, region):
    seg = paper_seg
    z0 = [0.0, -1.0, 0.0]  # Sec. 5: 2.5 m off the reference start
    late = seg.times[1:] > 15.0
    for use_region in (False, True):
        errs = _execute(seg, region, z0, use_region)
        assert errs[-1] < 1e-9  # lands on the end point
        assert np.all(np.diff(errs[:5]) < 0.0)  # closes the gap from the start
    errs = _execute(seg, region, z0, True)
    assert np.all(errs[late] < 1e-9)  # with the feasible cap: on the key points after 15 s
    # Started on the reference, both rules land on every key point.
    for use_region in (False, True):
        np.testing.assert_allclose(_execute(seg, region, seg.poses[0], use_region), 0.0, atol=1e-9)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"stride_length": 0.0}, "stride_length"),
        ({"stride_length": 0.2, "dt": 0}, "dt"),
        ({"stride_length": 0.2, "max_turn": -1.0}, "max_turn"),
    ],
)
def test_segment_rejects_bad_arguments(kwargs, match):
    with pytest.raises(TrajectoryError, match=match):
        segment(PaperReference(), **kwargs)
