"""The support-frame switch an action asks for (``diagnostics["support_plane"]``):
the plant measures in the new plane's frame from the next observation on."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.interface import Action
from welch_sim.metrics import summarize
from welch_sim.model.scene import base_body_id
from welch_sim.runner import default_plant_factory, run_loop
from welch_sim.scenario import load_scenario, with_overrides

WALL_X = 1.0  # corner: the glass face is the plane x = 1 m of the floor's frame


class _Stand:
    """Home stance, cups on; from tick ``at`` on, asks for the frame ``plane``."""

    name = "stand"

    def __init__(self, at: int, plane: str):
        self.at, self.plane, self.k = at, plane, 0
        self.seen = []

    def reset(self, observation, task):
        del task
        self.seen.append(observation)

    def act(self, observation):
        self.seen.append(observation)
        self.k += 1
        diag = {"support_plane": self.plane} if self.k > self.at else {}
        return Action(q=np.zeros((6, 4)), suction=np.ones(6), diagnostics=diag)

    def run_summary(self, t, pose):
        """Its own summary figures: the last recorded tick and its height along +y."""
        return {"stand_last_t": float(t[-1]), "stand_last_y": float(pose[-1, 1])}


def _run(plane: str, mode: str = "physics"):
    # At the scenario's stop, 0.515 m from the glass (its start is 1 m farther back).
    s = with_overrides(
        load_scenario("floor_to_wall"),
        run={"duration": 0.08},
        initial={"pose": [0.485, 0.0, -math.pi / 6]},
    )
    if mode == "kinematic":
        s = with_overrides(s, run={"mode": "kinematic"})
    captured = {}

    def factory(sc, geom, params):
        captured["plant"] = plant = default_plant_factory(sc, geom, params)
        return plant

    ctl = _Stand(3, plane)
    res = run_loop(s, plant_factory=factory, controller=ctl)
    return res, ctl, captured["plant"]


def test_switch_to_the_wall_frame_measures_from_the_glass():
    res, ctl, plant = _run("wall")
    assert res.policy_error is None and not res.fell and res.n == 8
    assert [w for _, w in res.events] == ["support frame: wall"]
    # Ticks 0..3 observed in the floor's frame, 4.. in the wall's.
    before, after = ctl.seen[1], ctl.seen[-1]
    assert before.pose[0] == pytest.approx(0.485, abs=0.01)
    assert before.height == pytest.approx(plant.geom.height, abs=0.02)
    # The wall frame (x along the wall = world -y, y up, z out of the glass, origin on
    # the edge), from the base's world position and axes.
    b = base_body_id(plant.model)
    pos = plant.data.xpos[b]
    rot = plant.data.xmat[b].reshape(3, 3)
    assert after.height == pytest.approx(WALL_X - pos[0], abs=2e-3)
    assert after.pose[0] == pytest.approx(-pos[1], abs=2e-3)
    assert after.pose[1] == pytest.approx(pos[2], abs=2e-3)
    # The body normal (world z) lies in the wall's plane: the wall's normal in body
    # coordinates is the body's -x rotated, horizontal in the body.
    np.testing.assert_allclose(after.normal, rot.T @ [-1.0, 0.0, 0.0], atol=2e-3)
    assert plant.tilt() == pytest.approx(math.pi / 2, abs=0.01)
    # The recorded pose changes frames with the observation.
    assert res.pose[3, 0] == pytest.approx(0.485, abs=0.01)
    assert res.pose[-1, 1] == pytest.approx(pos[2], abs=2e-3)
    # The controller's own figures reach summary.json, from the record.
    m = summarize(res)
    assert m["stand_last_t"] == pytest.approx(0.07)
    assert m["stand_last_y"] == res.pose[-1, 1]
    # reset() returns to the start's frame.
    plant.reset(np.array([0.485, 0.0, 0.0]), settle=0.0)
    assert plant.height() == pytest.approx(plant.geom.height, abs=1e-9)


def test_unknown_plane_stops_the_run_with_a_policy_error():
    res, _, _ = _run("ceiling")
    assert res.policy_error is not None and "support_plane" in res.policy_error
    assert "'ceiling'" in res.policy_error and res.n == 4
