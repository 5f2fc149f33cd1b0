"""Summary metrics and period bookkeeping on hand-made arrays."""

from __future__ import annotations

import numpy as np
import pytest

from controllers.planning import Segmentation
from welch_sim.disturbances import recovery_time
from welch_sim.exceptions import ScenarioError
from welch_sim.metrics import time_to_converge, time_to_reach
from welch_sim.runner import merge_short_last_period, prepare
from welch_sim.scenario import load_scenario, scenario_from_dict, with_overrides

T = np.arange(0, 10, 0.5)  # 20 samples, 0.5 s apart


def test_time_to_converge_and_reach():
    err = np.array([3, 2, 1, 0.04, 0.03, 0.2, 0.01, 0.01] + [0.01] * 12)
    assert time_to_reach(T, err, 0.05) == 1.5  # first sample under 5 cm
    assert time_to_converge(T, err, 0.05) == 3.0  # stays under from the 7th sample on
    assert time_to_converge(T, np.full(20, 0.1), 0.05) is None
    assert time_to_reach(T, np.full(20, 0.1), 0.05) is None
    assert time_to_converge(T, np.full(20, 0.01), 0.05) == 0.0


def test_recovery_time():
    err = np.full(20, 0.01)
    err[8:12] = 0.2  # the disturbance at t = 3.0 s shows from 4.0 s to 5.5 s
    # Back under 5 cm at 6.0 s and staying there 1 s: 3.0 s after the disturbance.
    assert recovery_time(T, err, 3.0, 0.05, 1.0) == pytest.approx(3.0)
    # Never out of the band after the disturbance: recovered at once.
    assert recovery_time(T, np.full(20, 0.01), 3.0, 0.05, 1.0) == 0.0
    never = np.full(20, 0.01)
    never[8:] = 0.3
    assert recovery_time(T, never, 3.0, 0.05, 1.0) is None


def test_merge_short_last_period():
    times = np.array([0.0, 1.0, 2.0, 2.05])
    poses = np.array([[0, 0, 0], [0.2, 0, 0], [0.4, 0, 0], [0.41, 0, 0]], dtype=float)
    seg = Segmentation(times=times, poses=poses, periods=np.diff(times), stride_length=0.2)
    merged = merge_short_last_period(seg, 0.2)
    assert np.allclose(merged.times, [0.0, 1.0, 2.05])
    assert np.allclose(merged.poses[-1], poses[-1]) and len(merged.poses) == 3
    assert np.allclose(merged.periods, [1.0, 1.05])
    assert merge_short_last_period(seg, 0.01) is seg


def test_periods_are_on_the_tick_grid_and_sum_to_the_reference():
    p = prepare(load_scenario("paper_kinematic"))
    times = p.task.period_times
    ticks = times / 0.01
    assert np.allclose(ticks, np.round(ticks), atol=1e-9)
    assert times[0] == 0.0 and times[-1] == pytest.approx(50.0)
    # Each boundary moved by at most half a tick from Eq. 17-18's key-point times.
    assert np.max(np.abs(times - p.task.segmentation.times)) <= 0.005 + 1e-9


def test_too_fast_a_reference_is_refused_before_running():
    s = scenario_from_dict(
        {
            "run": {"mode": "kinematic", "duration": 1.0},
            "reference": {"type": "line", "start": [0, 0], "velocity": [20.0, 0], "duration": 2},
        },
        source="fast.toml",
    )
    with pytest.raises(ScenarioError, match="fast.toml: reference: a stride period"):
        prepare(s)
    with pytest.raises(ScenarioError, match="run.duration"):
        prepare(with_overrides(load_scenario("paper_kinematic"), run={"duration": 0.004}))


def test_recovery_needs_the_hold_before_the_end():
    err = np.full(20, 0.01)
    err[15:18] = 0.2  # back in the band at 9.0 s, only 0.5 s before the end
    assert recovery_time(T, err, 3.0, 0.05, 1.0) is None
    assert recovery_time(T, err, 3.0, 0.05, 0.5) == pytest.approx(6.0)


def test_heading_error_counts_whole_turns_behind_a_spinning_reference():
    import types

    from welch_sim.metrics import heading_error

    t = np.arange(0.0, 10.0, 0.01)
    spin = 10.0 * t  # the reference turns on the spot at 10 rad/s
    still = np.zeros((t.size, 3))
    ref = np.column_stack([np.zeros_like(t), np.zeros_like(t), spin])
    e = heading_error(types.SimpleNamespace(pose=still, pose_ref=ref))
    np.testing.assert_allclose(e, -spin, atol=1e-12)  # 100 rad behind at the end
    # A robot that follows, measured as wrapped angles (a physics pose), is level with it,
    # also when the reference starts a turn further on (the same pose).
    wrapped = np.column_stack([np.zeros_like(t), np.zeros_like(t), np.angle(np.exp(1j * spin))])
    ahead = ref + [0.0, 0.0, 2.0 * np.pi]
    np.testing.assert_allclose(
        heading_error(types.SimpleNamespace(pose=wrapped, pose_ref=ahead)), 0.0, atol=1e-9
    )


@pytest.mark.parametrize("hot", [True, False])
def test_the_summary_labels_the_mpcs_solver_and_hot_start(hot):
    """A run's summary says which QP solver the MPC used and whether its steps started
    from the last active set (the two forms can part where OSQP's iteration limit decides
    a step: docs/performance.md); both are the scenario's settings."""
    from welch_sim.metrics import summarize
    from welch_sim.runner import run_loop

    s = with_overrides(
        load_scenario("paper_kinematic"),
        run={"duration": 0.5},
        controller={"qp_hot_start": hot, "qp_solver": "osqp"},
    )
    summary = summarize(run_loop(s))
    assert summary["qp_hot_start"] is hot and summary["qp_solver"] == "osqp"
