"""Physical disturbances act the way the scenario says, against no-disturbance runs."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.baselines import HoldHome
from welch_sim.runner import run_loop
from welch_sim.scenario import load_scenario, with_overrides

TS = 0.01
T_PUSH, DURATION = 0.05, 0.05


def _standing(scenario: str, disturbance: dict):
    s = with_overrides(
        load_scenario(scenario),
        run={"duration": 0.15, "video": False, "settle_time": 0.0},
        physics={"settle": 0.2},
        disturbance=disturbance,
    )
    return run_loop(s, controller=HoldHome())


@pytest.mark.parametrize("scenario", ["paper", "wall_climb"], ids=["floor", "wall"])
def test_a_push_displaces_the_body_along_its_impulse(scenario):
    """The body pose in the support-plane axes, against a run without the push: nothing
    before it, then a displacement pointing along the impulse (on the wall, whose plane
    axes are not the world's, too)."""
    base = _standing(scenario, {})
    k0 = int(round(T_PUSH / TS))
    k1 = int(round((T_PUSH + DURATION) / TS))  # the first tick after the push
    for impulse in ([4.0, 0.0], [0.0, -4.0], [-3.0, 3.0]):
        push = {"push": {"t": T_PUSH, "impulse": impulse, "duration": DURATION}}
        r = _standing(scenario, push)
        assert not r.fell and r.n == base.n
        assert np.array_equal(r.pose[: k0 + 1], base.pose[: k0 + 1])  # nothing before it
        d = r.pose[k1, :2] - base.pose[k1, :2]
        direction = np.asarray(impulse) / np.linalg.norm(impulse)
        assert np.linalg.norm(d) > 1e-4, (impulse, d)  # it moved the body
        assert float(d @ direction) > 0.95 * np.linalg.norm(d), (impulse, d)
