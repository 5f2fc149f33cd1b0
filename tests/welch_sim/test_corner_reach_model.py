"""The corner reach checks use the collision sizes of the MJCF model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from controllers.reach import CornerClearance
from welch_sim.model.params import load_model_params
from welch_sim.model.scene import load_scene


def test_corner_clearance_matches_the_model():
    model = load_scene("floor")
    c = CornerClearance()

    def geom(name):
        return model.geom(name)

    for j in range(1, 7):
        for link in ("coxa", "femur", "tibia"):
            g = geom(f"leg{j}_{link}_collision")
            assert g.type[0] == mujoco.mjtGeom.mjGEOM_CAPSULE
            assert g.size[0] == pytest.approx(c.link_radius)
        shank = geom(f"leg{j}_shank_collision")
        assert shank.size[0] == pytest.approx(c.shank_radius)
        # A capsule from the ankle: half-length size[1], centre that far below the ankle.
        assert 2.0 * shank.size[1] == pytest.approx(c.shank_length)
        np.testing.assert_allclose(np.abs(shank.pos), [0, 0, c.shank_length / 2], atol=1e-12)
    base = geom("base_collision")
    assert base.type[0] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert base.size[1] == pytest.approx(c.body_half_thickness)
    assert load_model_params().cup.radius == pytest.approx(c.cup_radius)
