"""Fixtures shared by the controller tests."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.interface import Observation


@pytest.fixture
def obs_at():
    """Factory of an observation at time ``t`` [s] and plane pose ``pose`` (x, y, theta):
    the body at its nominal height on a horizontal support, the given joints (default
    all 0) at rest, every cup touching."""

    def make(t, pose=(0.0, 0.0, 0.0), joints=None) -> Observation:
        return Observation(
            t=float(t),
            pose=np.asarray(pose, dtype=float),
            reference=np.zeros(3),
            key_point=np.zeros(3),
            period=0,
            gamma=0.0,
            height=0.31,
            normal=np.array([0.0, 0.0, 1.0]),
            joints=np.zeros(24) if joints is None else np.asarray(joints, dtype=float),
            joint_velocities=np.zeros(24),
            cups=np.ones(6),
        )

    return make
