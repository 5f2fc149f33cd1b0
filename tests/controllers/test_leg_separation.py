"""Geometry of the leg-separation measure (controllers/statics.py), pure numpy."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.geometry import RobotGeometry
from controllers.statics import adjacent_leg_separation, leg_segments, segment_distance

GEOM = RobotGeometry.from_params()
RADII = (0.02, 0.02, 0.02, 0.012, 0.035)


def test_segment_distance_against_dense_sampling():
    rng = np.random.default_rng(0)
    p = rng.normal(size=(120, 4, 3))
    p[:20, 3] = p[:20, 2] + 1e-3 * (p[:20, 1] - p[:20, 0])  # parallel pairs
    d = segment_distance(p[:, 0], p[:, 1], p[:, 2], p[:, 3])
    s = np.linspace(0.0, 1.0, 801)
    for k in range(len(p)):
        a = p[k, 0] + s[:, None] * (p[k, 1] - p[k, 0])
        b = p[k, 2] + s[:, None] * (p[k, 3] - p[k, 2])
        sampled = np.min(np.linalg.norm(a[:, None] - b[None], axis=-1))
        assert sampled - 4e-3 <= d[k] <= sampled + 1e-12


def test_segments_follow_the_legs():
    q = np.random.default_rng(1).uniform(-0.5, 0.5, size=(6, 4))
    seg = leg_segments(GEOM, q, 0.02)
    assert seg[:, 0, 0] == pytest.approx(GEOM.hip_in_body)
    assert seg[:, 4, 0] == pytest.approx(GEOM.foot_in_body(q))  # the cup's face
    lengths = np.linalg.norm(seg[:, :, 1] - seg[:, :, 0], axis=-1)
    assert lengths[:, :3] == pytest.approx(np.tile([GEOM.l1, GEOM.l2, GEOM.l3], (6, 1)))
    assert lengths[:, 3] + lengths[:, 4] == pytest.approx(np.full(6, GEOM.l4))


def test_clearance_at_home_and_when_adjacent_legs_cross():
    q = np.zeros((6, 4))
    home = adjacent_leg_separation(GEOM, q, RADII, 0.02)
    # the closest parts at home: the two coxas at their hips, R apart
    assert home == pytest.approx(np.full(6, GEOM.body_radius - 2 * RADII[0]))
    q[2, 0], q[3, 0] = np.pi / 3, -np.pi / 3  # legs 3 and 4 turned towards each other
    crossed = adjacent_leg_separation(GEOM, q, RADII, 0.02)
    # their leg lines meet R from each hip, inside both femurs: the axes intersect
    assert crossed[2] == pytest.approx(-2 * RADII[1], abs=1e-9)
    assert np.delete(crossed, 2) == pytest.approx(np.delete(home, 2))
