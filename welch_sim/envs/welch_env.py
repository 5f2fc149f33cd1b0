"""WelCH as a Gymnasium environment: the testbed's simulation, one control tick per step.

The environment steps the same :class:`welch_sim.runner.Session` as ``welch-sim run``:
the same plants, safety clamp, monitor and recorder. Driving its stride level with the
paper's MPC (:func:`paper_stride_policy`) reproduces the trajectory of ``welch-sim run``
exactly (tested).

Spaces (SI units, radians):

* Observation: a ``Dict`` of float64 ``Box`` es with the keys of
  :data:`controllers.interface.OBSERVATION_KEYS`: ``t`` (1), ``pose`` (3, plane pose on
  the support), ``reference`` (3, the reference pose now), ``key_point`` (3, where the
  current stride period ends), ``period`` (1), ``gamma`` (1, Gamma_B of the period),
  ``height`` (1), ``normal`` (3, the support normal in body coordinates), ``joints``
  (24), ``joint_velocities`` (24), ``cups`` (6, 1 in contact). The same keys a plug-in
  policy reads from the testbed's observation, so a policy trained here runs from the
  CLI unchanged (``[controller] policy``).
* Action, ``action_level="stride"``: ``Box`` of (S_l [m], Psi [rad], S_z [rad]),
  bounded by the feasible region D of the limb constraints (Eq. 8-11 with the MPC's
  margins: S_l in [0, max S_l over D], Psi in [-pi, pi], S_z in D's extent); the
  testbed's tripod gait, IK and suction schedule execute it over the task's stride
  periods, as they do for the MPC (with ``controller.stance_feedforward`` the stance
  legs' targets then lead by the load model's torques, as in ``welch-sim run``).
* Action, ``action_level="joint"`` (physics only): ``Box`` of 30 values, the 24 joint
  targets [rad] in ``leg1_q1 .. leg6_q4`` order within the joint ranges, then the six
  suction commands in [0, 1]. The servos ramp to the targets over the tick. The
  targets are the user's own: a scenario with ``controller.stance_feedforward`` is
  refused (ScenarioError), as ``welch-sim run`` refuses it with a joint-level plug-in.

Reward: ``-(|p - p_ref| + 0.1 m/rad |theta - theta_ref|)`` of the pose after the step
against the reference at that instant [m]: the tracking error, heading weighted as 10 cm
per radian. Terminated: the robot fell, a cup detached, or the simulation diverged.
Truncated: the scenario's duration is over; ``step`` then needs a ``reset``. A
``reset(seed=s)`` runs the episode with ``run.seed = s`` (the sensing noise and
disturbances); ``reset()`` uses the scenario's own seed first and then draws the next
seeds from the environment's random stream. ``info``: ``t``, the joint-limit
``violations`` and ``clamps`` so far, ``max_excess_rad``, ``detachments``,
``position_error_m``, and ``fell`` / ``diverged``.

Rendering: ``render_mode="rgb_array"`` returns the frame of the offscreen renderer the
videos use (:class:`welch_sim.video.FrameRenderer`), physics mode only: with
``mode="kinematic"`` (or a kinematic scenario) it is refused at construction
(ScenarioError), since the kinematic model has no bodies to draw.
"""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces

from controllers.frames import wrap_angle
from controllers.interface import OBSERVATION_KEYS, Action, ControllerError, checked_action
from controllers.paper import PaperStridePolicy, StrideGaitController
from welch_sim.exceptions import ScenarioError
from welch_sim.runner import Prepared, Session, prepare, with_stance_feedforward
from welch_sim.scenario import Scenario, load_scenario, with_overrides

_SIZES = {
    "t": 1,
    "pose": 3,
    "reference": 3,
    "key_point": 3,
    "period": 1,
    "gamma": 1,
    "height": 1,
    "normal": 3,
    "joints": 24,
    "joint_velocities": 24,
    "cups": 6,
}
_LOW = {"gamma": 0.0, "cups": 0.0, "period": 0.0, "normal": -1.0}
_HIGH = {"gamma": 1.0, "cups": 1.0, "normal": 1.0}
HEADING_WEIGHT = 0.1  # [m/rad] heading error in the reward, as metres per radian


class _Handed:
    """The stride policy of the environment: the stride its user hands to ``step``."""

    def reset(self, observation, task):
        pass

    def stride(self, observation, context):  # pragma: no cover - the env calls finish_tick
        raise ControllerError("the environment's stride comes from env.step(action)")


class WelchEnv(gymnasium.Env):
    """WelCH on the testbed (module docstring).

    Args:
        scenario: a shipped scenario's name, a TOML path or a Scenario.
        mode: ``"kinematic"`` or ``"physics"`` (default: the scenario's).
        action_level: ``"stride"`` or ``"joint"``.
        render_mode: None or ``"rgb_array"``.
        width, height: frame size of ``render()`` [px].
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper",
        mode: str | None = None,
        action_level: str = "stride",
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
    ):
        s = scenario if isinstance(scenario, Scenario) else load_scenario(str(scenario))
        run = {"video": False}
        if mode is not None:
            if mode not in ("kinematic", "physics"):
                raise ScenarioError(f"WelchEnv: mode must be kinematic or physics, got {mode!r}")
            run["mode"] = mode
        s = with_overrides(s, source=f"{s.source} (environment)", run=run)
        if action_level not in ("stride", "joint"):
            raise ScenarioError(
                f"WelchEnv: action_level must be stride or joint, got {action_level!r}"
            )
        if action_level == "joint" and s.run.mode == "kinematic":
            raise ScenarioError(
                "WelchEnv: action_level='joint' needs mode='physics' (the kinematic model "
                "moves the body by the stride of Eq. 3)"
            )
        if action_level == "joint" and s.controller.stance_feedforward:
            raise ScenarioError(
                f"{s.source}: controller.stance_feedforward leads the testbed's stance "
                "targets; with WelchEnv action_level='joint' the targets are the user's "
                "own: set it false (a policy can lead them itself, "
                "controllers/stance_feedforward.py)"
            )
        if render_mode is not None and render_mode not in WelchEnv.metadata["render_modes"]:
            raise ScenarioError(
                f"WelchEnv: render_mode must be None or rgb_array, got {render_mode!r}"
            )
        if s.run.mode != "physics":
            if render_mode is not None:
                raise ScenarioError(
                    f"WelchEnv: render_mode={render_mode!r} needs mode='physics' (the frames "
                    "are drawn from the physics model; the kinematic model has no bodies to "
                    "draw)"
                )
            self.metadata = {**WelchEnv.metadata, "render_modes": []}  # it renders nothing
        if render_mode is not None:
            from welch_sim.video import use_offscreen_gl

            use_offscreen_gl()  # before MuJoCo's first import, if it has not happened yet
        self.scenario = s
        self.action_level = action_level
        self.render_mode = render_mode
        self._size = (int(width), int(height))
        self.prepared: Prepared = prepare(s)
        geom = self.prepared.geom
        self.observation_space = spaces.Dict(
            {
                k: spaces.Box(
                    low=_LOW.get(k, -np.inf),
                    high=_HIGH.get(k, np.inf),
                    shape=(_SIZES[k],),
                    dtype=np.float64,
                )
                for k in OBSERVATION_KEYS
            }
        )
        if action_level == "stride":
            region = self.prepared.region
            psi = np.linspace(-math.pi, math.pi, 73)
            lo_z, hi_z = region.sz_range
            sz = np.linspace(lo_z, hi_z, 41)
            s_l_top = float(np.max(region.s_l_max(*np.meshgrid(psi, sz))))
            self.action_space = spaces.Box(
                low=np.array([0.0, -math.pi, lo_z]),
                high=np.array([s_l_top, math.pi, hi_z]),
                dtype=np.float64,
            )
        else:
            lo = np.concatenate([np.broadcast_to(geom.q_lower, (6, 4)).ravel(), np.zeros(6)])
            hi = np.concatenate([np.broadcast_to(geom.q_upper, (6, 4)).ravel(), np.ones(6)])
            self.action_space = spaces.Box(low=lo, high=hi, dtype=np.float64)
        self.session: Session | None = None
        self.observation = None  # the typed observation of the last reset/step
        self.stride_context = None  # the gait's context for the next stride (stride level)
        self._frames = None
        self._episodes = 0

    # ---- the controller the session runs ------------------------------------------
    def _controller(self):
        if self.action_level == "stride":  # with the scenario's stance feedforward, if any
            gait = StrideGaitController(
                self.prepared.geom, _Handed(), self.scenario.controller.gait, name="env stride"
            )
            return with_stance_feedforward(self.scenario, gait, self.prepared.params)
        return None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        s = self.scenario
        if seed is None and self._episodes:  # the episodes go on with the env's own stream
            seed = int(self.np_random.integers(0, 2**31 - 1))
        if seed is not None:
            s = with_overrides(s, source=s.source, run={"seed": int(seed)})
        self._episodes += 1
        ctrl = self._controller()
        self.session = sess = Session(s, prepared=self.prepared, controller=ctrl or _NoController())
        obs = sess.start()
        if obs is None:
            raise ScenarioError(f"{s.source}: the simulation diverged before the first step")
        sess.reset_controller(obs)
        self._start_tick(obs)
        if self._frames is not None:
            self._frames.close()
            self._frames = None
        return obs.as_dict(), self._info()

    def _start_tick(self, obs) -> None:
        self.observation = obs
        if self.action_level == "stride":
            self.stride_context = self.session.controller.begin_tick(obs)

    def step(self, action):
        sess = self.session
        if sess is None or self.observation is None:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        obs = self.observation
        a = np.asarray(action, dtype=float)
        if self.action_level == "stride":
            act = sess.controller.finish_tick(obs, self.stride_context, a)
            if sess.feedforward is not None:  # controller.stance_feedforward
                act = sess.feedforward.lead(obs, act)
        else:
            if a.shape != (30,):
                raise ControllerError(f"WelchEnv: a joint action has 30 values, got {a.shape}")
            act = Action(q=a[:24].reshape(6, 4), suction=a[24:])
        act = checked_action(act, "WelchEnv action")
        sess.record_diagnostics(act.diagnostics)
        detached_before = sess.totals["detachments"]
        go_on = sess.apply(act)
        detached = sess.totals["detachments"] > detached_before
        terminated = bool(sess.fell or sess.diverged or detached)
        truncated = bool(not terminated and not go_on)
        nxt = sess.observe()
        if nxt is None:  # diverged: keep the last observation
            terminated, truncated = True, False
            nxt = obs
        elif not (terminated or truncated):
            self._start_tick(nxt)
        self.observation = nxt
        reward = -_tracking_error(nxt)
        info = self._info()
        if terminated or truncated:
            self.observation = None  # the episode is over: step() needs a reset first
        return nxt.as_dict(), float(reward), terminated, truncated, info

    def _info(self) -> dict:
        sess = self.session
        tot = sess.totals
        obs = self.observation
        return {
            "t": float(obs.t),
            "violations": int(tot["violations"]),
            "max_excess_rad": float(tot["max_excess"]),
            "clamps": int(tot["clamps"]),
            "detachments": int(tot["detachments"]),
            "position_error_m": float(np.hypot(*(obs.pose[:2] - obs.reference[:2]))),
            "fell": bool(sess.fell),
            "diverged": bool(sess.diverged),
        }

    def render(self):
        if self.render_mode != "rgb_array" or self.session is None:
            return None
        plant = self.session.plant
        if self._frames is None:
            from welch_sim.video import FrameRenderer

            ref = self.prepared.task.reference
            ts = np.linspace(ref.t_start, ref.t_end, 600)
            self._frames = FrameRenderer(
                plant, *self._size, path_xy=ref.sample(ts)[0][:, :2], shadows=False
            )
        return self._frames.render()

    def close(self):
        if self._frames is not None:
            self._frames.close()
            self._frames = None

    def result(self):
        """The :class:`welch_sim.runner.RunResult` of the episode so far."""
        return self.session.result()


class _NoController:
    """The joint level: the environment's user sends every action itself."""

    name = "env joints"

    def reset(self, observation, task):
        pass

    def act(self, observation):  # pragma: no cover - the env applies its user's actions
        raise ControllerError("the environment's actions come from env.step(action)")


def _tracking_error(obs) -> float:
    d = obs.pose - obs.reference
    return float(math.hypot(d[0], d[1]) + HEADING_WEIGHT * abs(wrap_angle(d[2])))


def paper_stride_policy(env):
    """The paper's MPC as a stride policy of ``env`` (stride level): ``obs -> u``.

    It reads the environment's typed observation and the gait's context of the tick
    (``env.unwrapped.observation``, ``env.unwrapped.stride_context``), which the
    observation dict does not carry; the strides it returns are the ones ``welch-sim
    run`` applies.
    """
    base = env.unwrapped
    if base.action_level != "stride":
        raise ScenarioError("paper_stride_policy: the environment's action_level is not stride")
    policy = PaperStridePolicy(base.prepared.geom, base.scenario.controller)
    state = {"session": None}

    def act(obs_dict):
        del obs_dict
        if state["session"] is not base.session:  # a new episode
            state["session"] = base.session
            policy.reset(base.observation, base.session.task)
        u, _ = policy.stride(base.observation, base.stride_context)
        return u

    return act
