"""The paper's controller behind the testbed's interface (Fig. 5 of the paper).

    observation -> stride period of the task (Eq. 17-18) -> reference stride (Eq. 19
    common or Eq. 20 replanned) -> MPC (Eq. 13-15) -> u = u_r + upsilon* -> tripod
    gait -> IK -> joint targets + cup commands (an :class:`~controllers.interface.Action`)

Two layers, so that a user's stride policy can replace the MPC and keep the rest:

* :class:`StrideGaitController` (a :class:`~controllers.interface.Controller`) owns the
  stride periods and the tripod gait: at every tick it starts a new gait period when
  the task's period changes (from the observed pose), asks its stride policy for
  u = (S_l, Psi, S_z), and turns u into joint targets and suction commands.
* A stride policy (:class:`StridePolicy`): ``reset(observation, task)`` and
  ``stride(observation, context) -> u``; :class:`PaperStridePolicy` is the paper's
  (replanning and the constrained MPC). :func:`paper_controller` puts the two together.

Decisions (docs/decisions.md):

* The stride correction upsilon_{k-1} is reset to zero at the start of every stride
  period. The replanned reference stride of Eq. 20 already starts from the measured
  pose; carrying the previous period's correction over would count it twice.
* When the task's joint targets take effect at the tick's end (``Task.targets_at =
  "end"``, the physics plant's servo ramp), the gait is asked once per tick, for the
  targets at ``t + ts`` with the tick's stride (:meth:`TripodGait.commit` at ``t`` so
  the plan moves over the tick with it). The ramp starts from the previous tick's
  targets, except at a period start (or the first tick), where the gait is asked
  afresh at ``t`` and the ramp restarts there (``Action.q_from``). The cup commands are
  the gait's at ``t``, held over the tick. With ``"start"`` (the kinematic model) the
  targets are the gait's at ``t``.
* The gait gets the measured support surface of the observation (``normal``,
  ``height``), so swing feet land on the real surface (:mod:`controllers.gait`,
  "Measured surface"); the kinematic model measures the nominal one, which leaves the
  targets unchanged.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from controllers.exceptions import WelchError
from controllers.frames import wrap_angle
from controllers.gait import Gait, GaitConfig
from controllers.gait_pattern import GaitPattern, make_pattern
from controllers.geometry import RobotGeometry
from controllers.interface import Action, ControllerError, Observation, Task, finite_array
from controllers.limb import GaitLimbKernel, PeriodLimbKernel, PeriodState
from controllers.loads_model import (
    LoadBounds,
    LoadKernel,
    LoadModel,
    StackedKernel,
    feasible_fraction,
)
from controllers.mpc import MpcConfig, StrideMpc

REFERENCE_STRIDES = ("common", "replanned")
LIMB_MODELS = ("period_state", "semi_period")


@dataclasses.dataclass(frozen=True)
class PaperControllerConfig:
    """Settings of the paper's controller; the one source of its defaults.

    A scenario's ``[controller]`` table overrides these fields and those of ``mpc``
    (``dataclasses.replace``), its ``[gait]`` table those of ``gait``.
    """

    mpc: MpcConfig = MpcConfig()  # the MPC of Eq. 12-15
    gait: GaitConfig = GaitConfig()  # the gait (the paper's tripod by default)
    reference_stride: str = "replanned"  # "common" (Eq. 19) | "replanned" (Eq. 20)
    # "period_state": Eq. 8-11 on the configurations still ahead in the period (the
    # footholds really latched); "semi_period": Eq. 8-11 as printed (feet at p0 at t0)
    limb_model: str = "period_state"
    reference_stride_m: float | None = None  # [m] None = Eq. 16 mean of the feasible region
    # [ticks] an action computed from tick k's observation acts at tick k + latency_ticks
    # (the loop delays it, whatever the controller; controllers/latency.py)
    latency_ticks: int = 0
    latency_prediction: bool = False  # act for the tick the action reaches (Eq. 3 forward)
    # Not in the paper: a stride period also ends once the reference has turned by the
    # most the robot can turn with a whole reference stride (FeasibleRegion.
    # turn_with_stride), so a turn on the spot is cut into strides; false = Eq. 17 as
    # printed (distance only). The shipped references never turn that much in a period.
    segment_by_turn: bool = True
    # Not in the paper (docs/loads.md, "Load constraints"): the MPC also bounds the stance cups'
    # pull-off and slip margins, the stance servos' torque ratios and the adjacent legs'
    # clearance of a quasi-static load model (controllers/loads_model.py) at the gait's
    # events, linearised each step like the limb constraints; the margins in ``loads``.
    load_constraints: bool = False
    loads: LoadBounds = LoadBounds()
    # Not in the paper (servo_model = "speed_limited" only): how a stride the servos cannot
    # move in its period is cut back onto their bound (controllers/servo.py
    # StrideGovernor): "uniform" (S_l and S_z by one factor) or "turn_first" (the turn
    # kept, the straight stride shortened)
    servo_governor: str = "uniform"
    # Not in the paper: [s] per joint kind (q1..q4) a velocity feed-forward of the joint
    # targets sent, q + lead * dq/dt (the rate of the gait's targets over the tick). A
    # position servo with gain kp and damping c (its derivative gain plus the joint's)
    # trails a target moving at dq/dt by c / kp * dq/dt; a lead of c / kp sends the
    # target that far ahead. 0: the targets themselves (the paper).
    servo_lead: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    # Not in the paper (physics runs; docs/loads.md, "Load constraints"): the stance legs'
    # targets lead by the load model's servo torques over the stance gains, a gravity
    # feedforward through the position targets (controllers/stance_feedforward.py)
    stance_feedforward: bool = False

    def __post_init__(self):
        src = "controllers/paper.py: PaperControllerConfig"
        if self.reference_stride not in REFERENCE_STRIDES:
            raise WelchError(
                f"{src}.reference_stride = {self.reference_stride!r}, allowed {REFERENCE_STRIDES}"
            )
        from controllers.servo import GOVERNOR_MODES

        if self.servo_governor not in GOVERNOR_MODES:
            raise WelchError(
                f"{src}.servo_governor = {self.servo_governor!r}, allowed {GOVERNOR_MODES}"
            )
        if self.limb_model not in LIMB_MODELS:
            raise WelchError(f"{src}.limb_model = {self.limb_model!r}, allowed {LIMB_MODELS}")
        n = self.latency_ticks
        if isinstance(n, bool) or not isinstance(n, int) or n < 0:
            raise WelchError(f"{src}.latency_ticks = {n!r}, allowed integers >= 0")
        lead = self.servo_lead
        if len(lead) != 4 or not all(
            isinstance(v, int | float) and not isinstance(v, bool) and 0.0 <= v <= 0.1 for v in lead
        ):
            raise WelchError(f"{src}.servo_lead = {lead!r}, allowed 4 numbers in [0, 0.1] s")
        r = self.reference_stride_m
        if r is not None and not (isinstance(r, int | float) and math.isfinite(r) and r > 0):
            raise WelchError(f"{src}.reference_stride_m = {r!r}, allowed (0, inf) m or None")

    @property
    def ts(self) -> float:
        """[s] control period (the MPC's sampling time)."""
        return self.mpc.ts


@dataclasses.dataclass(eq=False)
class StrideContext:
    """Where the gait stands at a tick, for a stride policy."""

    t: float  # [s]
    period: int  # [-] current stride period (0-based)
    new_period: bool  # this tick starts the period
    period_start: float  # [s]
    period_length: float  # [s]
    gamma: float  # [-] Gamma_B(t)
    gamma_dot: float  # [1/s]
    gait: Gait  # the gait executing the strides (read it, do not drive it)


class StridePolicy(Protocol):
    """A stride-level policy: ``observation -> u = (S_l, Psi, S_z)``."""

    def reset(self, observation: Observation, task: Task) -> None: ...

    def stride(
        self, observation: Observation, context: StrideContext
    ) -> tuple[np.ndarray, Mapping[str, Any]]:
        """The stride u (3,) [m, rad, rad] for this tick and diagnostics to record."""
        ...


class PaperStridePolicy:
    """Replanned (or common) reference strides and the constrained MPC (Sec. 3-4).

    Args:
        geom: robot geometry.
        config: the controller's settings.
        mpc: the MPC to use (default: a new :class:`StrideMpc` of ``config.mpc``; tests
            pass one with injected faults).
        load_model: the robot's load model (required with ``config.load_constraints``).
    """

    def __init__(
        self,
        geom: RobotGeometry,
        config: PaperControllerConfig,
        mpc: StrideMpc | None = None,
        load_model: LoadModel | None = None,
    ):
        self.geom = geom
        self.config = config
        if config.load_constraints and load_model is None:
            raise ControllerError(
                "controllers/paper.py: PaperControllerConfig.load_constraints = true needs "
                "a load model (PaperStridePolicy(load_model=...))"
            )
        self.load_model = load_model if config.load_constraints else None
        pattern = config.gait.pattern
        self.mpc = mpc if mpc is not None else self._new_mpc(pattern)
        # One MPC per gait pattern (their limb rows differ); a gait switch picks its own.
        self._mpcs = {pattern: self.mpc}
        self._task: Task | None = None
        self._stepped = False
        self._u_ref = np.zeros(3)
        self._upsilon = np.zeros(3)
        self._last_mpc: StrideMpc | None = None

    def _new_mpc(self, pattern: GaitPattern) -> StrideMpc:
        if self.load_model is not None:
            limb = self._loaded(self._period_start_limb(pattern), pattern, 0.0, 0.0)
            return StrideMpc(self.geom, self.config.mpc, limb)
        if pattern.name == "tripod":
            return StrideMpc(self.geom, self.config.mpc)
        return StrideMpc(
            self.geom, self.config.mpc, GaitLimbKernel.period_start(self.geom, pattern)
        )

    def _period_start_limb(self, pattern: GaitPattern):
        """The limb functions of Eq. 8-11 (their generalisation for other gaits)."""
        if pattern.name == "tripod":
            return PeriodLimbKernel(self.geom, PeriodState.period_start(self.geom))
        return GaitLimbKernel.period_start(self.geom, pattern)

    def _loaded(self, limb, pattern: GaitPattern, gamma: float, heading: float, anchor=None):
        """``limb``'s rows followed by the load constraints of this step."""
        bounds = self.config.loads
        loads = LoadKernel(self.load_model, pattern, bounds, gamma, heading, anchor)
        return StackedKernel(limb, loads)

    @property
    def qp_recoveries(self) -> int:
        """QPs OSQP left at its iteration limit that the MPCs solved exactly from its
        last iterate (:meth:`controllers.mpc.StrideMpc._recovered`), over all gaits."""
        return sum(mpc.qp_recoveries for mpc in self._mpcs.values())

    def mpc_for(self, pattern: GaitPattern) -> StrideMpc:
        """The MPC whose limb rows are those of ``pattern``."""
        mpc = self._mpcs.get(pattern)
        if mpc is None:
            mpc = self._mpcs[pattern] = self._new_mpc(pattern)
        return mpc
        self._turns0 = 0.0

    def reset(self, observation: Observation, task: Task) -> None:
        self._task = task
        # Whole turns between the robot's (continuous) heading and the reference's at the
        # start: a start at theta and at theta + 2 pi is the same pose, not a turn to make.
        self._turns0 = (
            2.0 * np.pi * np.round((observation.pose[2] - observation.reference[2]) / (2.0 * np.pi))
        )
        if self._stepped:
            for mpc in self._mpcs.values():
                mpc.reset()
        self._u_ref = np.zeros(3)
        self._upsilon = np.zeros(3)
        self._last_mpc = None

    @staticmethod
    def _whole_turns(angle: float, wrapped: float) -> float:
        """The whole turns (2 pi k) that wrapping ``angle`` to ``wrapped`` took away.

        The headings are continuous, so a robot behind a spinning reference by more
        than half a turn must turn on the way it lags, not back the short way; 0 (the
        wrapped value exactly) whenever the lag is under half a turn.
        """
        # Python's round of a float is numpy's: to the nearest integer, halves to even
        # (a non-finite value passes as numpy's round would pass it).
        x = float((angle - wrapped) / (2.0 * np.pi))
        k = round(x) if math.isfinite(x) else x
        return float(2.0 * np.pi * k) if k != 0 else 0.0

    def stride(self, observation: Observation, context: StrideContext):
        task = self._task
        if task is None:
            raise ControllerError("controllers/paper.py: stride() called before reset()")
        z = observation.pose
        if context.new_period:
            seg = task.segmentation
            if self.config.reference_stride == "common":
                self._u_ref = np.asarray(seg.common_stride(context.period), dtype=float)
            else:
                self._u_ref = np.asarray(
                    seg.replanned_stride(context.period, z, task.stride_length), dtype=float
                )
                key = observation.key_point[2]
                turns = self._whole_turns(key - z[2] + self._turns0, self._u_ref[2])
                if turns:
                    self._u_ref[2] += turns
            self._upsilon = np.zeros(3)
            if self.load_model is not None:
                # The period's reference stride shortened (along itself) to the largest
                # fraction whose loads the constraints admit (docs/loads.md, "Load constraints").
                kernel = LoadKernel(
                    self.load_model,
                    context.gait.pattern,
                    self.config.loads,
                    context.gamma,
                    float(z[2]),
                )
                try:
                    self._u_ref = feasible_fraction(kernel, self._u_ref) * self._u_ref
                except (np.linalg.LinAlgError, WelchError):
                    pass  # the model failed: the MPC's own rows fail too, into its fallback
        z_ref = observation.reference
        xi = z - z_ref
        xi[2] = wrap_angle(xi[2])
        turns = self._whole_turns(z[2] - z_ref[2] - self._turns0, xi[2])
        if turns:  # (adding 0.0 would turn a -0.0 into 0.0)
            xi[2] += turns
        limb = None
        gait = context.gait
        mpc = self.mpc_for(gait.pattern)
        if context.new_period and mpc is not self._last_mpc and self._last_mpc is not None:
            mpc.reset()  # a gait switch: no warm start from another gait's last step
        self._last_mpc = mpc
        if self.config.limb_model == "period_state":
            if gait.pattern.name == "tripod":
                limb = PeriodLimbKernel(self.geom, gait.limb_state(context.t))
            else:
                limb = GaitLimbKernel(self.geom, gait.gait_state(context.t))
        if self.load_model is not None:
            if limb is None:
                limb = self._period_start_limb(gait.pattern)
            anchor = self._u_ref + self._upsilon  # the stride applied now
            limb = self._loaded(limb, gait.pattern, context.gamma, float(z[2]), anchor)
        res = mpc.step(
            xi, z_ref, self._u_ref, context.gamma, context.gamma_dot, self._upsilon, limb=limb
        )
        self._stepped = True
        self._upsilon = np.asarray(res.upsilon, dtype=float)
        diag = {
            "u_ref": self._u_ref,
            "mpc_iters": res.sqp_iters,
            "mpc_status": res.status,
            "mpc_ms": res.solve_ms,
            "mpc_fallback": res.fallback,
        }
        return np.asarray(res.u, dtype=float), diag


class StrideGaitController:
    """Joint-level controller from a stride policy: task periods, tripod gait, IK, suction.

    Args:
        geom: robot geometry.
        policy: the stride policy (:class:`PaperStridePolicy` for the paper's MPC).
        gait_config: tripod gait settings.
        name: how errors name the policy.
        surface_feedback: give the gait the observation's measured surface (else the
            nominal one).
        servo: the servos' speeds (:class:`controllers.servo.ServoSpeeds`); strides the
            servos cannot move within the period are scaled back
            (:class:`controllers.servo.StrideGovernor`). None: no limit (the paper).
        governor_mode: how the governor cuts a stride back (``"uniform"`` |
            ``"turn_first"``, :data:`controllers.servo.GOVERNOR_MODES`).
        servo_lead: (4,) [s] velocity feed-forward of the joint targets per joint kind
            (:attr:`PaperControllerConfig.servo_lead`; with ``targets_at = "end"`` only).
    """

    def __init__(
        self,
        geom: RobotGeometry,
        policy: StridePolicy,
        gait_config: GaitConfig | None = None,
        name: str = "stride policy",
        surface_feedback: bool = True,
        servo=None,
        governor_mode: str = "uniform",
        servo_lead=(0.0, 0.0, 0.0, 0.0),
    ):
        self.geom = geom
        self.servo_lead = np.asarray(servo_lead, dtype=float).reshape(4)
        # the lead per joint kind (4,) [s], None without one (decided once, not per tick)
        self._lead = self.servo_lead if self.servo_lead.any() else None
        self.surface_feedback = bool(surface_feedback)
        self.policy = policy
        self.gait_config = gait_config if gait_config is not None else GaitConfig()
        self.name = name
        self.gait = Gait(geom, self.gait_config)
        self.governor = None
        if servo is not None:
            from controllers.servo import StrideGovernor

            self.governor = StrideGovernor(geom, servo, self.gait_config, mode=governor_mode)
        self.task: Task | None = None
        self._period = -1
        self._prev = None  # the gait's command for the current tick's start
        self._prev_t = 0.0
        self._requested = None  # (t [s], pattern) asked for by request_gait

    def reset(self, observation: Observation, task: Task) -> None:
        self.task = task
        self.gait = Gait(self.geom, self.gait_config)
        if self.governor is not None:
            self.governor.ts = task.ts
        self._period = -1
        self._prev = None
        self._requested = None
        self.policy.reset(observation, task)

    def request_gait(self, kind: str, t: float) -> None:
        """Walk the shipped gait ``kind`` from the first period starting after ``t`` [s]
        (a reaction, e.g. to a failed cup); it overrides the configured switches."""
        self._requested = (float(t), make_pattern(kind))

    def _pattern_at(self, start: float):
        req = self._requested
        if req is not None and start > req[0] - 1e-9:
            return req[1]
        return self.gait_config.pattern_at(start)  # switches at a period boundary

    def begin_tick(self, observation: Observation) -> StrideContext:
        """Start the gait's stride period when the task's period changes; the tick's context.

        :meth:`act` calls it; an environment that lets its user choose the stride calls
        it when it hands out the observation, so that the user's policy sees the same
        context as the MPC does (``welch_sim.envs``).
        """
        task = self.task
        if task is None:
            raise ControllerError(f"{self.name}: act() called before reset()")
        t = observation.t
        i = observation.period  # the task's period at t (the observation carries it)
        new = i != self._period
        start, length = task.period_window(i)
        if new:
            self._period = i
            pattern = self._pattern_at(start)
            self.gait.start_period(start, length, observation.pose, pattern=pattern)
        g, gd = task.gamma(t, i)
        return StrideContext(
            t=t,
            period=i,
            new_period=new,
            period_start=start,
            period_length=length,
            gamma=g,
            gamma_dot=gd,
            gait=self.gait,
        )

    def act(self, observation: Observation) -> Action:
        ctx = self.begin_tick(observation)
        u, diag = self.policy.stride(observation, ctx)
        return self.finish_tick(observation, ctx, u, diag)

    def finish_tick(self, observation: Observation, ctx: StrideContext, u, diag=None) -> Action:
        """The tick's action for stride ``u`` (after :meth:`begin_tick`)."""
        u = _checked_stride(u, self.name)
        if self.governor is not None:
            u = self.governor(u, ctx.period_length)
        gait, t, task = self.gait, ctx.t, self.task
        surface = (observation.normal, observation.height) if self.surface_feedback else None
        if task.targets_at == "start":
            cmd = gait.step(t, u, surface_in_body=surface)
            q_from = None
            now = cmd
            q_sent = cmd.q
        else:
            prev = self._prev
            fresh = prev is None or abs(self._prev_t - t) > 1e-9 or ctx.new_period
            if fresh:  # the gait at t itself (which also makes u the stride from t on)
                prev = gait.step(t, u, surface_in_body=surface)
                q_from = prev.q
            else:  # the targets at t are the last tick's; u is the stride from t on
                gait.commit(t, u)
                q_from = None
            cmd = gait.step(t + task.ts, u, surface_in_body=surface)
            self._prev, self._prev_t = cmd, t + task.ts
            now = prev
            q_sent = cmd.q
            if self._lead is not None:  # the targets sent ahead by the servos' lag
                lead = self._lead / task.ts * (cmd.q - prev.q)
                if q_from is not None:
                    q_from = q_from + lead
                q_sent = cmd.q + lead
        diagnostics = dict(diag) if diag else {}
        diagnostics["u"] = u
        reachable = cmd.ik.reachable
        diagnostics["ik_unreachable"] = reachable.size - int(np.count_nonzero(reachable))
        diagnostics["phase"] = now.phase
        diagnostics["plan_pose"] = cmd.body_pose
        return Action(
            q=q_sent,
            suction=now.suction,
            q_from=q_from,
            stride=(u, ctx.gamma, ctx.gamma_dot),
            diagnostics=diagnostics,
        )


def _checked_stride(u, who: str) -> np.ndarray:
    return finite_array(
        u, (3,), who, "the stride", "3 numbers (S_l [m], Psi [rad], S_z [rad])", exact=True
    )


def paper_controller(
    geom: RobotGeometry,
    config: PaperControllerConfig | None = None,
    mpc: StrideMpc | None = None,
    servo=None,
    load_model: LoadModel | None = None,
) -> StrideGaitController:
    """The paper's controller: :class:`PaperStridePolicy` through the tripod gait (with the
    servo-speed governor when ``servo`` is given; ``load_model`` for the load constraints)."""
    config = config if config is not None else PaperControllerConfig()
    policy = PaperStridePolicy(geom, config, mpc=mpc, load_model=load_model)
    return StrideGaitController(
        geom,
        policy,
        config.gait,
        name="paper MPC",
        servo=servo,
        governor_mode=config.servo_governor,
        servo_lead=config.servo_lead,
    )
