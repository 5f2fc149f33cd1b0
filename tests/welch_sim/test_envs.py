"""The Gymnasium environments: the API checker, the same simulation as the CLI, the ends
of an episode."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import welch_sim.envs  # noqa: E402, F401 - registers the environments
from welch_sim.envs import paper_stride_policy  # noqa: E402
from welch_sim.runner import run_loop  # noqa: E402
from welch_sim.scenario import load_scenario, with_overrides  # noqa: E402


@pytest.mark.parametrize("env_id", ["WelCH-Walk-v0", "WelCH-Climb-v0"])
@pytest.mark.parametrize("level", ["stride", "joint"])
def test_check_env_passes(env_id, level):
    env = gym.make(env_id, action_level=level, render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # advice on unbounded / unscaled boxes
        check_env(env.unwrapped)
    env.reset(seed=1)
    frame = env.render()
    assert frame.shape == (480, 640, 3) and frame.dtype == np.uint8
    assert frame.std() > 5.0  # a picture, not a blank frame
    env.close()


def test_check_env_passes_in_kinematic_mode():
    env = gym.make("WelCH-Walk-v0", mode="kinematic")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        check_env(env.unwrapped)


def test_rendering_a_kinematic_environment_is_refused_at_construction():
    from welch_sim.exceptions import ScenarioError

    with pytest.raises(ScenarioError, match="render_mode='rgb_array' needs mode='physics'"):
        gym.make("WelCH-Walk-v0", mode="kinematic", render_mode="rgb_array")
    with pytest.raises(ScenarioError, match="needs mode='physics'"):
        gym.make("WelCH-Walk-v0", scenario="paper_kinematic", render_mode="rgb_array")


def _drive(env, steps):
    policy = paper_stride_policy(env)
    obs, _ = env.reset()
    rewards = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        rewards.append(reward)
        if terminated or truncated:
            break
    return env.unwrapped.result(), rewards, info


@pytest.mark.parametrize(
    "env_id, scenario, mode, seconds",
    [
        ("WelCH-Walk-v0", "paper_kinematic", "kinematic", 12.0),
        ("WelCH-Walk-v0", "paper", "physics", 2.0),
        ("WelCH-Climb-v0", "wall_climb", "physics", 2.0),
    ],
)
def test_the_paper_mpc_through_the_env_is_the_cli_run(env_id, scenario, mode, seconds):
    """Driving the stride level with the paper's MPC gives the rows of ``welch-sim run``:
    to 1e-9 in the kinematic model, bit for bit in physics."""
    steps = int(round(seconds / 0.01))
    env = gym.make(env_id, mode=mode)
    res, rewards, info = _drive(env, steps)
    ref = run_loop(
        with_overrides(load_scenario(scenario), run={"duration": seconds, "video": False})
    )
    assert res.n == ref.n == steps
    for field in ("pose", "u", "q", "q_cmd", "suction"):
        a, b = getattr(res, field), getattr(ref, field)
        if mode == "kinematic":
            assert np.max(np.abs(a - b)) <= 1e-9, field
        else:
            assert np.array_equal(a, b), field
    # The reward is the negative tracking error (restated from the rows).
    err = np.hypot(*(res.pose[-1, :2] - res.pose_ref[-1, :2]))
    assert -rewards[-2] == pytest.approx(
        err + 0.1 * abs(res.pose[-1, 2] - res.pose_ref[-1, 2]), abs=1e-9
    )
    assert info["violations"] == int(ref.violations.sum())


def test_truncated_at_the_scenario_duration(tmp_path):
    s = with_overrides(load_scenario("paper_kinematic"), run={"duration": 0.1})
    env = gym.make("WelCH-Walk-v0", scenario=s)
    obs, _ = env.reset(seed=3)
    ends = []
    for _ in range(10):
        obs, _, terminated, truncated, _ = env.step(np.array([0.1, 0.0, 0.0]))
        ends.append((terminated, truncated))
    assert ends[:-1] == [(False, False)] * 9 and ends[-1] == (False, True)
    assert obs["t"][0] == pytest.approx(0.1)
    with pytest.raises(gym.error.ResetNeeded):
        env.unwrapped.step(np.array([0.1, 0.0, 0.0]))
    env.reset()  # and a new episode starts
    env.step(np.array([0.1, 0.0, 0.0]))


def test_the_cli_observation_reads_like_the_env_observation():
    """A plug-in sees, key by key, the arrays the environment hands out for the same tick
    (so a policy that flattens the env's dict flattens the CLI's observation too)."""
    from controllers.interface import OBSERVATION_KEYS

    env = gym.make("WelCH-Walk-v0", mode="kinematic")
    obs_dict, _ = env.reset()
    typed = env.unwrapped.observation
    for key in OBSERVATION_KEYS:
        assert np.array_equal(np.asarray(typed[key]), obs_dict[key]), key
        assert typed[key].shape == obs_dict[key].shape
    flat = np.concatenate([typed[k] for k in OBSERVATION_KEYS])
    assert flat.shape == (70,) and np.array_equal(
        flat, np.concatenate([obs_dict[k] for k in OBSERVATION_KEYS])
    )


def test_letting_go_of_the_wall_terminates_the_episode():
    """Every cup off on the wall: the robot drops (a fall or detachments end it)."""
    env = gym.make("WelCH-Climb-v0", action_level="joint")
    env.reset()
    action = np.zeros(30)  # home posture, suction off
    steps = 0
    for _ in range(300):
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated:
            break
    assert terminated and not truncated
    assert info["fell"] or info["detachments"] > 0
    assert steps < 300


def test_targets_beyond_the_ranges_are_clamped_and_counted():
    env = gym.make("WelCH-Walk-v0", action_level="joint").unwrapped
    env.reset()
    action = np.concatenate([np.full(24, 5.0), np.ones(6)])  # every joint far beyond
    _, _, _, _, info = env.step(action)
    assert info["clamps"] == 24
    sent = env.result().q_cmd[-1]
    assert np.allclose(sent, env.prepared.geom.q_upper)


def test_the_env_applies_the_stance_feedforward_as_the_cli_does():
    """controller.stance_feedforward: the stride level driven by the paper's MPC gives
    ``welch-sim run``'s rows bit for bit with the stance legs' targets led (they differ
    from the run without it); the joint level, whose targets are the user's, refuses it."""
    from welch_sim.exceptions import ScenarioError
    from welch_sim.metrics import summarize

    seconds = 0.5
    steps = int(round(seconds / 0.01))

    def scenario(feedforward):
        return with_overrides(
            load_scenario("wall_payload_compliant"),
            run={"duration": seconds},
            controller={"load_constraints": False, "stance_feedforward": feedforward},
        )

    res, _, _ = _drive(gym.make("WelCH-Climb-v0", scenario=scenario(True)), steps)
    ref = run_loop(scenario(True))
    off = run_loop(scenario(False))
    assert res.n == ref.n == steps
    for field in ("pose", "u", "q", "q_cmd", "suction"):
        assert np.array_equal(getattr(res, field), getattr(ref, field)), field
    assert np.abs(res.q_cmd - off.q_cmd).max() > 1e-3  # [rad] the lead is there
    m = summarize(res)
    assert m["stance_feedforward_ticks"] == summarize(ref)["stance_feedforward_ticks"] > 0
    with pytest.raises(ScenarioError, match="stance_feedforward.*action_level='joint'"):
        gym.make("WelCH-Climb-v0", scenario=scenario(True), action_level="joint")


def test_the_readmes_gymnasium_snippet_runs():
    """The README's ```python block, executed as it stands."""
    import re
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    blocks = re.findall(r"^```python\n(.*?)^```", readme, re.S | re.M)
    snippet = next(b for b in blocks if "gym.make" in b)
    namespace: dict = {}
    exec(compile(snippet, "README.md", "exec"), namespace)  # noqa: S102 - the README's code
    env = namespace["env"].unwrapped
    assert env.scenario.run.mode == "physics" and env.action_level == "stride"
    assert namespace["frame"].shape == (480, 640, 3)
    assert namespace["frame"].dtype == np.uint8
    assert set(namespace["obs"]) == set(env.observation_space.spaces)
    assert namespace["info"]["t"] > 0.0  # it stepped


def test_the_environments_mode_defaults_to_the_scenarios():
    assert gym.make("WelCH-Walk-v0").unwrapped.scenario.run.mode == "physics"
    kin = gym.make("WelCH-Walk-v0", scenario="paper_kinematic").unwrapped
    assert kin.scenario.run.mode == "kinematic"
