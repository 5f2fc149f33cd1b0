"""Planar frame maths, against homogeneous transforms written out here."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controllers.frames import compose, express, place, relative_pose, wrap_angle

POSE = st.tuples(st.floats(-5, 5), st.floats(-5, 5), st.floats(-7, 7))


def homogeneous(pose) -> np.ndarray:
    """3x3 homogeneous transform of the frame at ``pose`` (frame -> plane)."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


@settings(max_examples=50, deadline=None)
@given(s=POSE, p=POSE)
def test_compose_is_the_product_of_the_transforms(s, p):
    want = homogeneous(s) @ homogeneous(p)
    got = compose(np.array(s), np.array(p))
    np.testing.assert_allclose(homogeneous(got), want, atol=1e-12)
    assert got[2] == pytest.approx(s[2] + p[2], abs=1e-12)  # not wrapped


@settings(max_examples=50, deadline=None)
@given(s=POSE, w=POSE)
def test_relative_pose_inverts_compose(s, w):
    s, w = np.array(s), np.array(w)
    rel = relative_pose(s, w)
    np.testing.assert_allclose(
        homogeneous(rel), np.linalg.solve(homogeneous(s), homogeneous(w)), atol=1e-9
    )
    np.testing.assert_allclose(compose(s, rel), w, atol=1e-9)


def test_batched_poses_give_the_single_pose_results():
    rng = np.random.default_rng(3)
    s = rng.uniform([-5, -5, -7], [5, 5, 7], size=(4, 5, 3))
    w = rng.uniform([-5, -5, -7], [5, 5, 7], size=(4, 5, 3))
    comp, rel = compose(s, w), relative_pose(s, w)
    assert comp.shape == rel.shape == (4, 5, 3)
    for i in np.ndindex(4, 5):
        np.testing.assert_allclose(comp[i], compose(s[i], w[i]), rtol=0, atol=1e-14)
        np.testing.assert_allclose(rel[i], relative_pose(s[i], w[i]), rtol=0, atol=1e-14)
    # one start pose broadcast over many
    np.testing.assert_allclose(
        compose(s[0, 0], w),
        np.stack([compose(s[0, 0], v) for v in w.reshape(-1, 3)]).reshape(w.shape),
        atol=1e-14,
    )


@settings(max_examples=50, deadline=None)
@given(pose=POSE)
def test_place_and_express_are_the_transform_and_its_inverse(pose):
    pts = np.random.default_rng(0).uniform(-1, 1, size=(6, 2))
    hom = np.column_stack([pts, np.ones(6)])
    placed = place(pose, pts)
    np.testing.assert_allclose(placed, (homogeneous(pose) @ hom.T).T[:, :2], atol=1e-12)
    np.testing.assert_allclose(
        express(pose, pts), np.linalg.solve(homogeneous(pose), hom.T).T[:, :2], atol=1e-12
    )
    np.testing.assert_allclose(express(pose, placed), pts, atol=1e-12)
    assert placed.shape == pts.shape


def test_wrap_angle_range():
    a = np.linspace(-20, 20, 2001)
    w = wrap_angle(a)
    assert np.all((w >= -math.pi) & (w < math.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(a), atol=1e-12)
    # math.remainder rounds to the nearest multiple of 2 pi: the same away from +-pi
    rem = np.array([math.remainder(v, 2 * math.pi) for v in a])
    inner = np.abs(rem) < math.pi - 1e-6
    np.testing.assert_allclose(w[inner], rem[inner], atol=1e-12)
    assert wrap_angle(math.pi) == pytest.approx(-math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(-math.pi)


def _bits(a) -> bytes:
    return np.asarray(a, dtype=np.float64).tobytes()


def test_the_scalar_paths_give_the_bits_of_the_array_paths():
    # A few points, one pose and one angle take a path of Python floats; the array path
    # (many points, batched poses, arrays of angles) evaluates the same IEEE operations,
    # so the two must agree to the last bit (the shipped runs' outputs depend on it).
    rng = np.random.default_rng(11)
    poses = rng.uniform([-5, -5, -20], [5, 5, 20], size=(200, 3))
    for pose in poses:
        pts = rng.uniform(-2, 2, size=(int(rng.integers(1, 17)), 2))
        # the same points repeated past the scalar path's size take the array path
        many = np.tile(pts, (40 // len(pts) + 1, 1))[:40]
        n = len(pts)
        assert _bits(place(pose, pts)) == _bits(place(pose, many)[:n])
        assert _bits(express(pose, pts)) == _bits(express(pose, many)[:n])
        assert place(pose, pts).shape == pts.shape
    w = rng.uniform([-5, -5, -20], [5, 5, 20], size=(200, 3))
    comp, rel = compose(poses[:, None], w[:, None]), relative_pose(poses[:, None], w[:, None])
    for i in range(200):
        assert _bits(compose(poses[i], w[i])) == _bits(comp[i, 0])
        assert _bits(relative_pose(poses[i], w[i])) == _bits(rel[i, 0])
    angles = np.concatenate(
        [rng.uniform(-40, 40, 500), [math.pi, -math.pi, 0.0, -0.0, 3 * math.pi]]
    )
    wrapped = wrap_angle(angles)
    for a, want in zip(angles, wrapped, strict=True):
        assert _bits(wrap_angle(float(a))) == _bits(want)
        assert _bits(wrap_angle(a)) == _bits(want)  # a numpy float64
        assert isinstance(wrap_angle(float(a)), np.float64)
