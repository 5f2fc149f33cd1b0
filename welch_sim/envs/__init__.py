"""Gymnasium environments of the testbed (optional extra ``[gym]``).

Importing this module registers:

* ``WelCH-Walk-v0``: the paper's floor scenario (``scenario="paper"``);
* ``WelCH-Climb-v0``: the glass wall (``scenario="wall_climb"``).

Keyword arguments of ``gymnasium.make``: ``scenario=`` (a shipped name, a TOML path or a
:class:`welch_sim.scenario.Scenario`), ``mode="kinematic" | "physics"`` (default the
scenario's), ``action_level="stride" | "joint"``, ``render_mode="rgb_array"`` (physics
mode only; refused in kinematic mode). See
:class:`welch_sim.envs.welch_env.WelchEnv` for the spaces, the reward and the ends of an
episode.
"""

from __future__ import annotations

try:
    import gymnasium
except ImportError as exc:  # pragma: no cover - the extra is missing
    raise ImportError("welch_sim.envs needs Gymnasium: pip install -e '.[gym]'") from exc

from welch_sim.envs.welch_env import WelchEnv, paper_stride_policy

ENV_IDS = ("WelCH-Walk-v0", "WelCH-Climb-v0")

for _id, _scenario in zip(ENV_IDS, ("paper", "wall_climb"), strict=True):
    if _id not in gymnasium.registry:
        gymnasium.register(
            id=_id,
            entry_point="welch_sim.envs.welch_env:WelchEnv",
            kwargs={"scenario": _scenario},
        )

__all__ = ["ENV_IDS", "WelchEnv", "paper_stride_policy"]
