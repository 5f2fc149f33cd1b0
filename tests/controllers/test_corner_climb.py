"""The composite floor-to-wall-and-climb controller (controllers/corner_climb.py) without
physics: its climb reference and task, its phases, its climb figures."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.corner_climb import CornerClimb, climb_reference, climb_task
from controllers.paper import PaperControllerConfig

CLIMB = CornerClimb()


def test_climb_reference_goes_straight_up_the_wall_at_its_speed():
    ref = climb_reference((0.2, -0.1, 0.7), t0=80.0, distance=1.0, speed=0.05)
    pose, vel = ref.sample(np.array([79.0, 80.0, 90.0, 100.0, 110.0]))
    np.testing.assert_allclose(pose[:, 0], 0.2)
    np.testing.assert_allclose(pose[:, 2], 0.7)  # heading held
    np.testing.assert_allclose(pose[:, 1], [-0.1, -0.1, 0.4, 0.9, 0.9])
    np.testing.assert_allclose(vel[2], [0.0, 0.05, 0.0])


def test_climb_task_cuts_strides_of_one_length_on_the_tick_grid():
    geom = CLIMB.geom
    cfg = PaperControllerConfig()
    task = climb_task((0.0, 0.0, 0.3), 80.0, 1.0, 0.05, geom, cfg)
    poses = np.asarray(task.segmentation.poses)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    # Eq. 17: every key point one stride from the last, but the last period.
    np.testing.assert_allclose(steps[:-1], task.stride_length, atol=1e-9)
    assert steps[-1] <= task.stride_length + 1e-9
    assert poses[-1, 1] == pytest.approx(1.0)
    assert task.period_times[-1] == pytest.approx(100.0)  # the climb's end
    k = (task.period_times - 80.0) / cfg.mpc.ts
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)
    assert np.all(np.diff(task.period_times) > 0)


def test_phases_transition_then_switch_then_the_paper_controller(obs_at):
    c = CLIMB
    c.reset(obs_at(0.0))
    a = c.act(obs_at(10.0))
    q, s, _ = c.transition.targets(10.0)
    np.testing.assert_allclose(a.q, q)
    np.testing.assert_allclose(a.suction, s)
    assert "support_plane" not in a.diagnostics
    # At the switch: the transition's final stance (every joint 0, six cups on), and the
    # request to measure in the wall's frame.
    a = c.act(obs_at(c.switch_time))
    assert a.diagnostics["support_plane"] == "wall"
    np.testing.assert_allclose(a.q, 0.0, atol=1e-12)
    np.testing.assert_allclose(a.suction, 1.0)
    # Next tick: the paper controller from the measured pose, its own climb reference.
    start = (0.1, 0.5, 1.2)
    t1 = c.switch_time + 0.01
    a = c.act(obs_at(t1, start))
    assert c.phase == "climb" and c.t_switch == pytest.approx(t1)
    assert a.diagnostics["support_plane"] == "wall"
    assert a.diagnostics["mpc_status"]  # the MPC ran
    ref = c.task.reference.pose(t1 + 10.0)
    np.testing.assert_allclose(ref, [0.1, 0.5 + 0.05 * 10.0, 1.2], atol=1e-12)
    # After the climb's end (1 m at 0.05 m/s: 20 s): the last targets held, six cups on.
    last = c.act(obs_at(t1 + 0.01, start))
    a = c.act(obs_at(t1 + 20.0, start))
    assert c.phase == "stand"
    np.testing.assert_allclose(a.q, last.q)
    np.testing.assert_allclose(a.suction, 1.0)
    assert a.diagnostics["support_plane"] == "wall"


def test_run_summary_measures_the_climb_against_its_reference(obs_at):
    c = CLIMB
    c.reset(obs_at(0.0))
    c.act(obs_at(c.switch_time))
    t1 = c.switch_time + 0.01
    c.act(obs_at(t1, (0.0, 0.0, 0.0)))
    t = t1 + 0.01 * np.arange(3000)
    pre = np.arange(-5, 0) * 0.01 + t1  # floor-frame ticks before the switch: ignored
    ref = c.task.reference.pose(t)
    pose = ref + np.array([0.003, -0.004, 0.02])  # 5 mm off, 0.02 rad off
    tt = np.concatenate([pre, t])
    pp = np.concatenate([np.full((5, 3), 9.0), pose])
    out = c.run_summary(tt, pp)
    assert out["climb_start_s"] == pytest.approx(t1)
    assert out["climb_height_gained_m"] == pytest.approx(1.0, abs=1e-9)
    assert out["climb_rms_position_error_m"] == pytest.approx(0.005)
    assert out["climb_rms_position_error_after_settle_m"] == pytest.approx(0.005)
    assert out["climb_max_position_error_m"] == pytest.approx(0.005)
    assert out["climb_rms_heading_error_rad"] == pytest.approx(0.02)
    assert math.isfinite(out["climb_final_position_error_m"])
    # No climb (reset, the transition not over): every key None.
    c.reset(obs_at(0.0))
    assert all(v is None for v in c.run_summary(tt, pp).values())
