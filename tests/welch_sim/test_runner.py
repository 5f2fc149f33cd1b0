"""The closed loop: the paper's claims as measured numbers, and every shipped scenario.

Expectations come from the paper's statements and from geometry (S_hor,max, Table 1
joint ranges), never from the code's own output.
"""

from __future__ import annotations

import numpy as np
import pytest

from controllers.geometry import RobotGeometry
from welch_sim.metrics import position_error, summarize
from welch_sim.runner import make_controller, make_geometry, run_loop
from welch_sim.scenario import load_scenario, shipped_scenarios, with_overrides

GEOM = RobotGeometry.from_params()
TOL = 1e-3  # [rad] a joint counts as out of range beyond this (issue contract)


@pytest.fixture(scope="module")
def kinematic_runs():
    """The paper's three kinematic experiments over the whole 50 s reference."""
    out = {}
    for name in ("paper_kinematic", "paper_unconstrained", "paper_common_reference"):
        r = run_loop(load_scenario(name))
        out[name] = (r, summarize(r))
    return out


def _excess(q):
    lo, hi = GEOM.q_lower, GEOM.q_upper
    return np.maximum(np.maximum(lo - q, q - hi), 0.0)


def test_constrained_kinematic_run_keeps_every_joint_in_range(kinematic_runs):
    r, m = kinematic_runs["paper_kinematic"]
    assert r.n == 5000
    # Independent of the counters: the logged joint angles themselves.
    assert _excess(r.q).max() <= TOL
    assert m["joint_limit_violations"] == 0
    assert m["command_clamps"] == 0
    # The limb constraint of Eq. 10 holds on the realised configurations.
    assert m["max_stretch_m"] <= GEOM.s_hor_max + 1e-9


def test_unconstrained_run_drives_joint_3_out_of_range_but_arrives_sooner(kinematic_runs):
    rc, mc = kinematic_runs["paper_kinematic"]
    ru, mu = kinematic_runs["paper_unconstrained"]
    exc = _excess(ru.q)
    assert exc[..., 2].max() > TOL  # joint 3 leaves its range (Fig. 10)
    assert mu["joint_limit_violations"] > 0
    assert mu["max_stretch_m"] > GEOM.s_hor_max
    # Both converge; without the constraints the body reaches the reference sooner.
    assert mu["time_to_reach_s"] is not None and mc["time_to_reach_s"] is not None
    assert mu["time_to_reach_s"] < mc["time_to_reach_s"]
    assert mu["final_position_error_m"] < 0.05 and mc["final_position_error_m"] < 0.05


def test_replanned_reference_strides_track_better_than_common(kinematic_runs):
    rr, mr = kinematic_runs["paper_kinematic"]
    rc, mcom = kinematic_runs["paper_common_reference"]
    k10 = int(round(10.0 / 0.01))
    er, ec = position_error(rr)[k10], position_error(rc)[k10]
    assert er * 5.0 <= ec  # Fig. 11-12: replanned error at t = 10 s >= 5x smaller
    assert mr["rms_heading_error_rad"] <= mcom["rms_heading_error_rad"]
    assert mcom["time_to_reach_s"] is not None  # the common reference converges too
    assert mcom["final_position_error_m"] < 0.05


def test_kinematic_plant_and_gait_plan_agree():
    """The plant steps Eq. 3 on its own (one evaluation per tick); the gait plans by
    straight lines along the applied strides: the two agree at every tick."""
    s = with_overrides(load_scenario("paper_kinematic"), run={"duration": 6.0})
    geom, _ = make_geometry(s)
    inner = make_controller(s, geom)
    worst = []

    class Watch:
        def reset(self, obs, task):
            inner.reset(obs, task)

        def act(self, obs):
            action = inner.act(obs)
            worst.append(float(np.max(np.abs(action.diagnostics["plan_pose"] - obs.pose))))
            return action

    r = run_loop(s, controller=Watch())
    assert len(worst) == r.n == 600
    assert max(worst) < 1e-9
    assert np.linalg.norm(r.pose[-1, :2] - r.pose[0, :2]) > 0.3  # it walked


def test_physics_floor_tracks_the_paper_reference():
    """Physics, floor, 20 s (the full 50 s run is the slow test below)."""
    s = with_overrides(load_scenario("paper"), run={"duration": 20.0, "video": False})
    r = run_loop(s)
    m = summarize(r)
    assert not m["fell"]
    assert m["joint_limit_violations"] == 0
    assert m["command_clamps"] == 0
    assert m["rms_position_error_m"] <= 0.05  # after the 15 s settle time
    assert _excess(r.q).max() <= TOL


@pytest.mark.slow
@pytest.mark.parametrize("name", ["paper", "figure_eight"])
def test_physics_floor_full_runs(name):
    r = run_loop(with_overrides(load_scenario(name), run={"video": False}))
    m = summarize(r)
    assert not m["fell"] and m["joint_limit_violations"] == 0 and m["command_clamps"] == 0
    assert m["rms_position_error_m"] <= 0.05


@pytest.mark.parametrize("name", sorted(shipped_scenarios()))
def test_every_shipped_scenario_runs_safely_for_a_few_seconds(name):
    s = with_overrides(load_scenario(name), run={"duration": 8.0, "video": False})
    r = run_loop(s)
    m = summarize(r)
    assert r.n == 800
    assert np.all(np.isfinite(r.pose))
    # A joint-level controller sends joints; u is recorded where it reports a stride in
    # its diagnostics (floor_to_wall's walk with the paper's controller), NaN elsewhere.
    joint_level = s.plugin is not None and s.plugin.level == "joint"
    if joint_level:
        u = r.u[: r.n]
        assert np.all(np.isnan(u).all(axis=-1) | np.isfinite(u).all(axis=-1))
    else:
        assert np.all(np.isfinite(r.u))
    assert not m["fell"]
    if s.controller.mpc.limb_constraints:
        assert m["joint_limit_violations"] == 0
        assert m["command_clamps"] == 0


def test_same_scenario_twice_gives_identical_rows(tmp_path):
    s = with_overrides(load_scenario("paper_kinematic"), run={"duration": 4.0})
    a, b = run_loop(s), run_loop(s)
    for field in ("pose", "u", "q", "q_cmd", "suction", "mpc_iters"):
        assert np.array_equal(getattr(a, field), getattr(b, field)), field
    assert a.mpc_status == b.mpc_status


def test_the_fall_thresholds_are_scenario_parameters():
    """A tilt threshold below any real body's tilt stops a physics run at its first tick
    as fallen; the shipped thresholds let the same run go on."""
    base = with_overrides(load_scenario("paper"), run={"duration": 0.5, "video": False})
    strict = run_loop(with_overrides(base, physics={"fall_tilt": 1e-9}))
    assert strict.fell and not strict.diverged and strict.n == 1
    assert any("fell" in text for _, text in strict.events)
    assert not run_loop(base).fell
