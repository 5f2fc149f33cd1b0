"""The outside edge's scene ``ledge`` and the first phases of ``floor_to_wall_outside``
in physics (on the top: the side and front cups forward, the body forward)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import controllers.convex_transition as convex_transition
from welch_sim.inclination import LEDGE_DISTANCE, ledge_distance, scene_inclination
from welch_sim.model.generated import LEDGE_SITE_DEPTH, LEDGE_TOP
from welch_sim.model.scene import load_scene, support_planes
from welch_sim.scenario import load_scenario, with_overrides


def test_ledge_names():
    assert ledge_distance("ledge") == LEDGE_DISTANCE
    assert ledge_distance("ledge:2.5") == 2.5
    assert ledge_distance("ledge:0.3") is None and ledge_distance("corner") is None
    assert scene_inclination("ledge:2.5") is None
    with pytest.raises(ValueError, match=r"ledge:DIST with DIST in \[0.5, 100\] m"):
        scene_inclination("ledge:0.3")


@pytest.mark.parametrize("dist", [LEDGE_DISTANCE, 2.0, 50.0])
def test_ledge_planes_and_solid(dist):
    m = load_scene(f"ledge:{dist}")
    planes = support_planes(m)
    assert list(planes) == ["floor", "wall"]
    top, face = planes["floor"], planes["wall"]
    np.testing.assert_allclose(top.origin, 0.0, atol=1e-12)
    np.testing.assert_allclose(top.normal, [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(face.origin, [dist, 0, -LEDGE_SITE_DEPTH], atol=1e-12)
    np.testing.assert_allclose(face.normal, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(face.rotation[:, 1], [0, 0, 1], atol=1e-12)  # y up
    # The solid from the geoms: the top's upper face at z = 0 ending at x = dist, the
    # face's box below it with its face at x = dist; probe points either side.
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    ids = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in ("floor", "wall")}

    def inside(p):
        hit = []
        for g in ids.values():
            rel = np.asarray(d.geom_xmat[g]).reshape(3, 3).T @ (p - d.geom_xpos[g])
            hit.append(bool((np.abs(rel) <= m.geom_size[g] + 1e-12).all()))
        return any(hit)

    for p, want in (
        ((dist - 0.1, 0.0, -0.01), True),  # just under the top
        ((dist - 0.1, 0.0, 0.01), False),  # just over it
        ((dist - 0.01, 0.0, -0.5), True),  # just behind the face
        ((dist + 0.01, 0.0, -0.5), False),  # just in front of it
        ((dist + 0.01, 0.0, -LEDGE_TOP / 2), False),  # beside the edge
        ((-0.6, 0.0, -0.01), True),  # under the home stance's cups (rims 0.47 m out)
        ((0.0, 0.6, -0.01), True),
    ):
        assert inside(np.array(p)) is want, p


def test_first_phases_on_the_top(transition):
    c = convex_transition.make()
    labels = [s.label for s in c.transition.plan.steps]
    t_end = c.transition.segments[labels.index("body forward")].t1
    s = with_overrides(load_scenario("floor_to_wall_outside"), run={"duration": round(t_end, 2)})
    res, summary, _, made = transition.run(s, convex_transition)
    transition.check_clean(summary)
    assert transition.off_plan(res, made.transition, first=1) == 0
    _check_touch_depths(made.transition, until=res.t[-1] - res.t[0])


def _check_touch_depths(player, until: float) -> None:
    """Every cup arriving before ``until`` [s] after the start reported contact at a
    press below the descent's 1 mm (DESCENT_PRESS): the contact arrival's 2 mm cap never
    acts, so the ledge's default press does not change the run (docs/surfaces.md, "An
    outside (convex) edge", "The arrival's press")."""
    from controllers.corner_descent import DESCENT_PRESS

    tm = player.timing
    assert tm.arrival == "contact" and tm.press == pytest.approx(0.002)
    arrivals = [
        k
        for k, s in enumerate(player.segments)
        if s.target is not None and s.t0 + tm.release + s.swing_time + tm.settle <= until
    ]
    assert arrivals
    for k in arrivals:
        touch = player.touch(k)
        assert touch is not None, k  # the cup reported contact
        _, depth = touch  # the press commanded when contact was reported
        assert depth < DESCENT_PRESS, (k, depth)


@pytest.mark.slow
def test_whole_transition_onto_the_face(transition):
    res, summary, plant, made = transition.run(
        load_scenario("floor_to_wall_outside"), convex_transition
    )
    transition.check_clean(summary)
    assert summary["final_surface"] == "wall"
    assert 0.0 < summary["transition_time_s"] < summary["duration_s"]
    # Standing on the face: the body normal horizontal, out of the face (+x), the body
    # centre about the walk's height (0.31 m) from it and below the edge.
    pos, rot = transition.base(plant)
    assert rot[:, 2] @ np.array([1.0, 0.0, 0.0]) > np.cos(np.radians(3.0))
    assert abs(pos[0] - LEDGE_DISTANCE - 0.31) < 0.02 and pos[2] < -0.3
    _check_touch_depths(made.transition, until=summary["duration_s"])
