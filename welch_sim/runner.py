"""The closed loop of Fig. 5 and the scenario runner that records its outputs.

One tick, owned by :class:`controllers.interface.Controller`:

    plant.sense() -> (+ sensing noise, + the task's reference and key point) observation
    -> controller.act(observation) -> action -> plant.apply(t, action) (safety clamp,
    physics steps) -> monitor.check (limits, stretch, detachments at every physics step)
    -> record

The paper's controller (task periods, replanned strides, MPC, tripod gait, IK, suction
schedule) is :func:`controllers.paper.paper_controller`; a scenario's ``[controller]
policy`` replaces it by a user's (:mod:`welch_sim.plugins`). :class:`Session` is the
loop's state, shared by :func:`run_loop` and the Gymnasium environments
(:mod:`welch_sim.envs`), so both step the same simulation.
"""

from __future__ import annotations

import collections
import dataclasses
import math
import time
import traceback
from pathlib import Path

import numpy as np

from controllers.feasible import FeasibleRegion
from controllers.gait import max_lift_height
from controllers.geometry import RobotGeometry
from controllers.interface import (
    Action,
    Controller,
    ControllerError,
    Observation,
    Task,
    checked_action,
    short_repr,
)
from controllers.latency import PredictiveController, hold_action
from controllers.limb import LimbBounds, stretch_yaw
from controllers.paper import paper_controller
from controllers.params import DEFAULT_PARAMS_PATH, load_params
from controllers.planning import Segmentation, segment
from controllers.references import reference_from_config
from controllers.servo import ServoSpeeds, retime_for_servos
from welch_sim.disturbances import PoseNoise, install_physical, parse_disturbances
from welch_sim.exceptions import ScenarioError, one_line
from welch_sim.monitor import Monitor, speed_check
from welch_sim.plugins import PolicyError, make_plugin
from welch_sim.scenario import Scenario


@dataclasses.dataclass(frozen=True)
class RecordField:
    """One recorded quantity: a row per control tick."""

    name: str
    shape: tuple  # per-row shape
    dtype: type
    diagnostic: str | None = None  # key of Action.diagnostics that fills it (else the loop)
    default: object = 0  # value when a controller's diagnostics lack it


#: Everything a run records per tick, in one list (the RunResult fields of the same names).
RECORD_FIELDS = (
    RecordField("t", (), float),  # [s]
    RecordField("pose", (3,), float),  # measured (true) plane pose
    RecordField("pose_ref", (3,), float),  # reference pose
    RecordField("u", (3,), float, "u", math.nan),  # applied stride [m, rad, rad]
    RecordField("u_ref", (3,), float, "u_ref", math.nan),  # reference stride of the period
    RecordField("period", (), int),  # stride period of the task
    RecordField("mpc_iters", (), int, "mpc_iters", 0),  # QPs of the MPC step
    RecordField("mpc_status", (), object, "mpc_status", ""),  # "solved" | "fallback_..."
    RecordField("mpc_ms", (), float, "mpc_ms", math.nan),  # [ms] wall time of the MPC step
    RecordField("mpc_fallback", (), bool, "mpc_fallback", False),
    RecordField("q", (6, 4), float),  # [rad] measured joints at the tick end
    RecordField("q_cmd", (6, 4), float),  # [rad] joint targets sent (after the clamp)
    RecordField("suction", (6,), float),  # cup commands
    RecordField("violations", (), int),  # joint-steps over the limits inside the tick
    RecordField("max_excess", (), float),  # [rad]
    RecordField("clamps", (), int),  # targets the safety layer clamped
    RecordField("stretch", (), float),  # [m] largest horizontal stretch
    RecordField("detached", (), int),  # cup detachments
    RecordField("unreachable", (), int, "ik_unreachable", 0),  # IK targets beyond reach
    RecordField("speed_over", (), int),  # joint-steps faster than the no-load speed
    RecordField("speed_ratio", (), float),  # [-] largest |joint rate| / no-load speed
    RecordField("pose_seen", (3,), float),  # pose the controller was given (noise, estimate)
    # gait phase per leg at the tick (STANCE 0, SWING 1; -1 when the controller gives
    # none); for gait.png, not a timeseries.csv column
    RecordField("phase", (6,), int, "phase", -1),
)
_DIAGNOSTIC_FIELDS = tuple(f for f in RECORD_FIELDS if f.diagnostic is not None)


@dataclasses.dataclass
class RunResult:
    """Everything a run produced, as arrays (one row per control step, RECORD_FIELDS)."""

    scenario: Scenario
    t: np.ndarray  # (n,) [s]
    pose: np.ndarray  # (n, 3) measured
    pose_ref: np.ndarray  # (n, 3)
    u: np.ndarray  # (n, 3) applied stride (NaN where a joint-level controller gave none)
    u_ref: np.ndarray  # (n, 3) reference stride of the current period
    period: np.ndarray  # (n,) int
    mpc_iters: np.ndarray  # (n,) int
    mpc_status: np.ndarray  # (n,) str
    mpc_ms: np.ndarray  # (n,)
    mpc_fallback: np.ndarray  # (n,) bool
    q: np.ndarray  # (n, 6, 4) measured joints
    q_cmd: np.ndarray  # (n, 6, 4) commanded joints
    suction: np.ndarray  # (n, 6)
    violations: np.ndarray  # (n,) joint-steps over the limits inside each tick
    max_excess: np.ndarray  # (n,) [rad]
    clamps: np.ndarray  # (n,)
    stretch: np.ndarray  # (n,) [m]
    detached: np.ndarray  # (n,)
    unreachable: np.ndarray  # (n,) leg targets beyond reach (IK flags) inside each tick
    phase: np.ndarray  # (n, 6) gait phase per leg (0 stance, 1 swing, -1 unknown)
    segmentation: Segmentation
    geom: RobotGeometry  # the geometry (and joint ranges) of this run
    period_times: np.ndarray  # (n_periods + 1,) [s] period boundaries on the tick grid
    region: FeasibleRegion
    stride_length: float
    wall_time_s: float
    fell: bool
    diverged: bool
    interrupted: bool
    n: int  # rows filled
    events: list  # (t, text) disturbances and notes
    disturbances: object  # welch_sim.disturbances.Disturbances
    timing: dict  # seconds per stage
    controller: str = "paper MPC"  # what controlled the run
    policy_error: str | None = None  # a plug-in's failure that stopped the run
    speed_over: np.ndarray | None = None  # (n,) joint-steps over the no-load speed
    speed_ratio: np.ndarray | None = None  # (n,) largest |joint rate| / no-load speed
    servo: object = None  # controllers.servo.ServoSpeeds of a speed-limited run, else None
    retiming: object = None  # controllers.servo.Retiming of a speed-limited run
    stride_scaled: int = 0  # ticks whose stride the servo-speed governor scaled back
    # QPs at OSQP's iteration limit the paper's MPC solved exactly (None: another policy)
    mpc_qp_recoveries: int | None = None
    cups: dict | None = None  # welch_sim.vacuum.VacuumCups.report() of a vacuum-cup run
    pose_seen: np.ndarray | None = None  # (n, 3) the pose the controller was given
    loads: object = None  # welch_sim.loads.LoadMonitor of a physics run (None: kinematic)
    surfaces: object = None  # welch_sim.surfaces.CupSurfaces of a corner run, else None
    controller_summary: dict | None = None  # a plug-in's run_summary(t, pose), summary.json
    # (ticks with the stance feedforward applied, stance ticks it skipped): None without it
    feedforward_counts: tuple[int, int] | None = None
    # (t of its tick, leg 1..6) of the run's first cup lost during stance, else None
    first_detachment: tuple[float, int] | None = None


@dataclasses.dataclass(frozen=True, eq=False)
class Prepared:
    """Everything a run needs before the robot moves (:func:`prepare`)."""

    geom: RobotGeometry
    params: object  # controllers.params.WelchParams
    task: Task
    region: FeasibleRegion
    servo: object = None  # controllers.servo.ServoSpeeds (physics.servo_model = "speed_limited")
    no_load_speeds: np.ndarray | None = None  # (4,) [rad/s] the speed check (None: no check)
    retiming: object = None  # controllers.servo.Retiming (speed-limited runs)
    recorded_reference: object = None  # the reference the tracking is measured against


def params_path(s: Scenario) -> Path:
    """The robot parameter file ``s`` runs with: its ``physics.params``, read beside the
    scenario file like ``reference.path``, else the shipped one."""
    return s.base_dir / s.physics.params if s.physics.params else DEFAULT_PARAMS_PATH


def make_geometry(s: Scenario) -> tuple[RobotGeometry, object]:
    """The robot's geometry and parameters; a physics run also checks the model's tables
    (masses, servos, cups, contacts) and the scenario against them
    (:func:`check_odometry_fit`) here, before any output is written."""
    params = load_params(params_path(s))
    if s.run.mode == "physics":
        from welch_sim.model import params as model_params

        check_odometry_fit(s, model_params.model_params(params))
    return RobotGeometry.from_params(params), params


def make_controller(s: Scenario, geom: RobotGeometry, servo=None, params=None) -> Controller:
    """The scenario's controller: a plug-in (``[controller] policy``) or the paper's
    (with the servo-speed governor of ``servo``, a :class:`controllers.servo.ServoSpeeds`;
    with ``controller.load_constraints`` the load model of ``params``, default the
    scenario's; an unset ``gait.landing_hold`` resolved for the run's cups,
    :func:`with_landing_hold`; with ``controller.stance_feedforward`` in a physics run
    wrapped by :class:`controllers.stance_feedforward.StanceFeedforward` at the stance
    gains of ``[physics] stance_stiffness``, the paper's controller and a stride-level
    plug-in alike: the feedforward leads the stance targets of the testbed's gait; a
    joint-level plug-in sends its own targets and refuses it, :func:`check_plugin_level`)."""
    if params is None and (
        s.run.mode == "physics" or s.controller.load_constraints
    ):  # read once for the landing hold, the load model and the feedforward's gains
        params = make_geometry(s)[1]
    if s.run.mode == "physics" and s.controller.gait.landing_hold is None:
        s = with_landing_hold(s, params)
    if s.plugin is not None:
        p = s.plugin
        check_plugin_level(s)
        ctrl = make_plugin(p.policy, p.level, p.options, s.base_dir, geom, s.controller)
        return ctrl if p.level == "joint" else with_stance_feedforward(s, ctrl, params)
    load_model = None
    if s.controller.load_constraints:
        load_model = scenario_load_model(s, params)
    ctrl = paper_controller(geom, s.controller, servo=servo, load_model=load_model)
    return with_stance_feedforward(s, ctrl, params, load_model)


def check_plugin_level(s: Scenario) -> None:
    """A joint-level plug-in's run: physics, without ``controller.stance_feedforward``.

    The kinematic model moves the body by the stride of Eq. 3, which a joint-level
    policy does not give; the feedforward leads the stance targets of the testbed's
    gait (a stride-level plug-in's or the paper's), and a joint-level policy sends its
    own targets (the Gymnasium environment's joint level refuses it for the same reason).

    Raises:
        ScenarioError: either combination, naming the scenario file and the key.
    """
    if s.plugin is None or s.plugin.level != "joint":
        return
    if s.run.mode == "kinematic":
        mode = s.flags.get("run.mode", "run.mode")
        raise ScenarioError(
            f"{s.blame('controller.level')}: a joint-level policy needs run.mode = "
            f'"physics", got "kinematic" ({mode}; the kinematic model moves the body by '
            "the stride of Eq. 3)"
        )
    if s.controller.stance_feedforward:
        level = s.flags.get("controller.level", "controller.level")
        raise ScenarioError(
            f"{s.blame('controller.stance_feedforward')}: must be false with "
            f'controller.level = "joint" ({level}; a joint-level policy sends its own '
            "targets; the feedforward leads the stance targets of the testbed's gait), "
            "got true"
        )


def scenario_load_model(s: Scenario, params=None):
    """The controller's quasi-static load model of the scenario's robot (``params``,
    default the scenario's), scene and ``[physics]`` payload."""
    from welch_sim.loads import controller_load_model

    params = params if params is not None else make_geometry(s)[1]
    ph = s.physics
    return controller_load_model(params, s.run.scene, ph.payload_kg, ph.payload_offset)


def with_stance_feedforward(s: Scenario, ctrl, params=None, load_model=None):
    """``ctrl`` wrapped by :class:`controllers.stance_feedforward.StanceFeedforward` where
    the scenario asks for it (``controller.stance_feedforward`` in a physics run), at the
    stance gains of ``[physics] stance_stiffness`` and with ``load_model`` (default
    :func:`scenario_load_model`); else ``ctrl`` itself."""
    if not (s.controller.stance_feedforward and s.run.mode == "physics"):
        return ctrl
    # the stance servos' gains as the plant runs them ([physics] stance_stiffness)
    from controllers.stance_feedforward import StanceFeedforward
    from welch_sim.model import params as model_params

    params = params if params is not None else make_geometry(s)[1]
    if load_model is None:
        load_model = scenario_load_model(s, params)
    a = model_params.model_params(params).actuator
    kp = np.array([a.kp, a.kp, a.kp, a.cup_kp]) * np.asarray(s.physics.stance_stiffness)
    return StanceFeedforward(ctrl, load_model, kp)


def stance_feedforward_of(controller):
    """The :class:`controllers.stance_feedforward.StanceFeedforward` in ``controller``'s
    chain of wrappers (their ``inner``), or None."""
    from controllers.stance_feedforward import StanceFeedforward

    c = controller
    while c is not None:
        if isinstance(c, StanceFeedforward):
            return c
        c = vars(c).get("inner") if hasattr(c, "__dict__") else None
    return None


def servo_speeds(s: Scenario, params):
    """``(servo, no_load)``: the profile speeds of a speed-limited run
    (:class:`controllers.servo.ServoSpeeds`, else None) and the no-load speeds (4,) the
    monitor checks (physics runs and speed-limited ones; else None)."""
    limited = s.physics.servo_model == "speed_limited"
    if s.run.mode != "physics" and not limited:
        return None, None
    from welch_sim.model import params as model_params

    act = model_params.model_params(params).actuator
    servo = ServoSpeeds(act.joint_speeds) if limited else None
    return servo, np.asarray(act.joint_no_load_speeds, dtype=float)


def controller_name(s: Scenario) -> str:
    if s.plugin is not None:
        return f"{s.plugin.level} policy {s.plugin.policy}"
    return "paper MPC"


def reference_stride_length(s: Scenario, geom: RobotGeometry):
    """Eq. 16 mean stride of the feasible region (the MPC's margins included)."""
    c = s.controller
    check_margins(s, geom)
    bounds = LimbBounds.from_geometry(
        geom, stretch_max=geom.s_hor_max - c.mpc.stretch_margin, yaw_margin=c.mpc.yaw_margin
    )
    # With gait switches the periods are cut for the shortest Eq. 16 stride of the gaits
    # the run uses (docs/gaits.md); the region returned is the first gait's.
    regions = [FeasibleRegion.compute(geom, bounds, pattern=p) for p in c.gait.patterns]
    region = regions[0]
    mean = min(r.mean_stride for r in regions)
    length = c.reference_stride_m if c.reference_stride_m is not None else mean
    # The longest stride the MPC can take: the feasible region's, within its S_l box.
    longest = min(float(np.max(region.s_l_max_grid)), float(c.mpc.upsilon_max[0]))
    if c.reference_stride_m is not None and not c.reference_stride_m <= longest:
        raise ScenarioError(
            f"{s.source}: controller.reference_stride_m: must be in (0, {longest:.4f}] m "
            f"(the longest stride of the feasible region D within controller.upsilon_max), "
            f"got {c.reference_stride_m}"
        )
    return region, float(length)


def check_margins(s: Scenario, geom: RobotGeometry) -> None:
    """The MPC's margins leave the nominal stance (u = 0) inside the limb bounds.

    Raises:
        ScenarioError: naming the file, the key and its allowed range for this robot.
    """
    mpc = s.controller.mpc
    stretch0, yaw0 = stretch_yaw(np.zeros(3), geom)
    lo, hi = geom.joint_lower[0], geom.joint_upper[0]
    room = {
        "stretch_margin": (geom.s_hor_max - float(np.max(stretch0)), "m"),
        "yaw_margin": (float(min(np.min(yaw0) - lo, hi - np.max(yaw0))), "rad"),
    }
    for key, (limit, unit) in room.items():
        value = getattr(mpc, key)
        if not value < limit:
            raise ScenarioError(
                f"{s.source}: controller.{key}: must be in [0, {limit:.4f}) {unit} (the "
                f"nominal stance must stay inside the limb bounds), got {value}"
            )


def check_lift_height(s: Scenario, geom: RobotGeometry) -> None:
    """``gait.lift_height`` within the robot's reach (:func:`controllers.gait.max_lift_height`).

    Raises:
        ScenarioError: naming the file, the key and this robot's range.
    """
    h = s.controller.gait.lift_height
    limit = max_lift_height(geom)
    if not h <= limit:
        raise ScenarioError(
            f"{s.blame('gait.lift_height')}: must be in (0, {limit:.4f}] m (the highest lift "
            f"of the nominal foot at which the leg's IK keeps every joint in range), got {h}"
        )


def max_payload_kg(params) -> float:
    """[kg] The sanity bound of ``physics.payload_kg``: the most the six joint-2 servos
    could hold with the legs in the nominal stance on the floor, less the robot.

    In the nominal stance (all joints 0) a cup's vertical force F acts L2 ahead of
    joint 2 and under joints 3 and 4, so joint 2 holds F L2 alone; six legs at their
    torque limit hold ``6 force_limit / L2`` newtons, the weight of robot and payload
    (the links' own weight ignored: the bound is an upper one).
    """
    from welch_sim.loads import GRAVITY
    from welch_sim.model.layout import build_tree, total_mass
    from welch_sim.model.params import model_params

    mp = model_params(params)
    weight = 6.0 * mp.actuator.force_limit / mp.geometry.l2
    return weight / GRAVITY - total_mass(build_tree(mp))


def check_payload(s: Scenario, params) -> None:
    """``physics.payload_kg`` at most :func:`max_payload_kg` (checked when it is set).

    Raises:
        ScenarioError: naming the file, the key and this robot's range.
    """
    kg = s.physics.payload_kg
    if kg <= 0.0:
        return
    limit = max_payload_kg(params)
    if not kg <= limit:
        raise ScenarioError(
            f"{s.blame('physics.payload_kg')}: must be in [0, {limit:.1f}] kg (the most six "
            f"joint-2 servos at their torque limit hold in the nominal stance, 6 force_limit "
            f"/ (g l2), less the robot's mass), got {kg}"
        )


#: [bytes] the most a run's records (RECORD_FIELDS and the sampled reference) may take;
#: a longer run is refused before it starts (about 4.6 h of simulated time at ts = 10 ms).
MAX_RECORD_BYTES = 1 << 30
DETACHMENT_EVENTS = 100  # cup detachments a run's summary.json events list one by one


def record_bytes_per_tick() -> int:
    """[bytes] one tick's row of the records (object fields count as a pointer)."""
    row = sum(int(np.prod(f.shape, dtype=int)) * np.dtype(f.dtype).itemsize for f in RECORD_FIELDS)
    return row + 3 * 8  # the reference pose sampled at the tick


def check_record_size(s: Scenario, duration: float) -> None:
    """Refuse a run whose records cannot be held in :data:`MAX_RECORD_BYTES`."""
    ts = s.controller.ts
    per_tick = record_bytes_per_tick()
    n = int(round(duration / ts))
    if n * per_tick > MAX_RECORD_BYTES:
        longest = MAX_RECORD_BYTES // per_tick * ts
        raise ScenarioError(
            f"{s.blame('run.duration')}: {duration:g} s is {n} ticks of {ts:g} s, whose "
            f"records would take {n * per_tick / 2**30:.1f} GiB; allowed <= {longest:.0f} s "
            f"({MAX_RECORD_BYTES / 2**30:.0f} GiB): shorten the run (--duration)"
        )


def prepare(s: Scenario) -> Prepared:
    """Everything a run needs before the robot moves; raises on bad input.

    Builds the geometry, the reference and its segmentation on the tick grid (the
    :class:`Task`), and checks them against the run, so that bad input is reported
    before any output is written (:func:`welch_sim.app.run_scenario` calls it first).
    """
    ts = s.controller.ts
    geom, params = make_geometry(s)
    check_payload(s, params)
    reference = reference_from_config(s.reference, base_dir=s.base_dir, source=s.blame("reference"))
    t0 = reference.t_start
    length = reference.t_end - t0
    duration = s.run.duration if s.run.duration is not None else length
    if duration > length + 1e-9 and "reference" in s.flags and "run.duration" not in s.flags:
        # The file's duration was set for the file's reference: with a reference from a
        # flag (--reference-csv) and no --duration, the run lasts at most the new one.
        duration = length
    if t0 + duration > reference.t_end + 1e-9:
        raise ScenarioError(
            f"{s.blame('run.duration')}: must be <= the reference's length "
            f"{length:.3f} s, got {duration}"
        )
    check_record_size(s, duration)
    check_lift_height(s, geom)
    region, stride_len = reference_stride_length(s, geom)
    engage = s.controller.gait.suction_engage
    # Every swing, (1 - duty) of the period, outlasts the cups' engage lead (overlap).
    pattern = max(s.controller.gait.patterns, key=lambda p: p.duty)
    gait_min = engage / (1.0 - pattern.duty) + ts
    # Only the reference the run covers is segmented (and one period beyond it): the
    # periods of the run are those of the whole reference's segmentation.
    # (None where no turn is feasible with the stride: the distance alone cuts, Eq. 17)
    max_turn = (
        (region.turn_with_stride(stride_len) or None) if s.controller.segment_by_turn else None
    )
    seg = segment(reference, stride_len, dt=ts, until=t0 + duration, max_turn=max_turn)
    covers_end = seg.times[-1] >= reference.t_end  # Eq. 18's last period is part of it
    servo, no_load = servo_speeds(s, params)
    recorded = reference
    retiming = None
    if servo is not None:  # periods the servos can move in (controllers/servo.py)
        retiming = retime_for_servos(seg, reference, geom, servo, s.controller.gait)
        reference, seg = retiming.reference, retiming.segmentation
    if covers_end:
        seg = merge_short_last_period(seg, max(MIN_PERIOD_S, gait_min))
    # Stride periods start and end on control ticks: the controller and the plant act at
    # ticks, so a period boundary between two ticks is moved to the nearest one (<= ts/2).
    tick_times = t0 + np.round((np.asarray(seg.times, dtype=float) - t0) / ts) * ts
    tick_times = np.maximum.accumulate(tick_times)
    for j in range(1, len(tick_times)):  # every period at least one tick long
        tick_times[j] = max(tick_times[j], tick_times[j - 1] + ts)
    shortest = float(np.min(np.diff(tick_times)))
    if shortest < gait_min - 1e-9:
        turn = ""
        if max_turn is not None:
            i = int(np.argmin(np.diff(tick_times)))
            if abs(seg.poses[i + 1, 2] - seg.poses[i, 2]) >= max_turn - 1e-9:
                turn = (
                    f" (it turns {max_turn:.3f} rad in it; the robot turns at most "
                    f"{max_turn / gait_min:.1f} rad/s: {max_turn:.3f} rad per stride)"
                )
        raise ScenarioError(
            f"{s.blame('reference')}: a stride period of {shortest:.3f} s is too short for "
            f"the {pattern.name} gait{turn}; allowed >= {gait_min:.3f} s (gait.suction_engage / "
            f"(1 - duty) + ts): "
            "slow the reference down or lower gait.suction_engage"
        )
    if duration < ts - 1e-12:
        raise ScenarioError(
            f"{s.blame('run.duration')}: must be >= controller.ts = {ts} s, got {duration}"
        )
    targets_at = "start" if s.run.mode == "kinematic" else "end"
    task = Task(
        reference=reference,
        segmentation=seg,
        period_times=tick_times,
        stride_length=stride_len,
        ts=ts,
        t0=t0,
        duration=duration,
        targets_at=targets_at,
    )
    check_plugin_level(s)
    return Prepared(
        geom=geom,
        params=params,
        task=task,
        region=region,
        servo=servo,
        no_load_speeds=no_load,
        retiming=retiming,
        recorded_reference=recorded,
    )


class Session:
    """One run's loop state: plant, controller, monitor, recorder, noise and the task.

    :func:`run_loop` drives it with the scenario's controller; the Gymnasium
    environments drive the same object with their user's actions, so an environment
    and ``welch-sim run`` step the same simulation.

    Args:
        s: the scenario.
        prepared: :func:`prepare`'s result when the caller already has it.
        plant_factory: ``(scenario, geom, params) -> plant`` (default by ``run.mode``).
        controller: the controller (default :func:`make_controller`).
    """

    def __init__(self, s: Scenario, prepared=None, plant_factory=None, controller=None):
        self.s = s
        p = prepared if prepared is not None else prepare(s)
        self.prepared = p
        self.geom = p.geom
        factory = plant_factory if plant_factory is not None else default_plant_factory
        self.plant = factory(s, p.geom, p.params)
        task = p.task
        if task.targets_at != self.plant.targets_at:
            task = dataclasses.replace(task, targets_at=self.plant.targets_at)
        self.task = task
        if controller is None:
            controller = make_controller(s, p.geom, servo=p.servo, params=p.params)
            self.controller_name = controller_name(s)
        else:
            self.controller_name = getattr(controller, "name", type(controller).__name__)
        # Computation latency (controller.latency_ticks): actions wait in a queue and act
        # n ticks after their observation (controllers/latency.py).
        self.latency = s.controller.latency_ticks
        self._queue: collections.deque = collections.deque()
        if self.latency and s.controller.latency_prediction:
            controller = PredictiveController(controller, self.latency)
        self.controller = controller
        self.feedforward = stance_feedforward_of(controller)  # None without it
        self._feedforward_skip_logged = False
        self.monitor = Monitor(p.geom)
        self.loads = None
        if getattr(self.plant, "model", None) is not None:
            from welch_sim.loads import LoadMonitor

            self.loads = LoadMonitor(self.plant, task.n_ticks)
        self.surfaces = None  # the plane each cup holds, in scenes with two (corner, ledge)
        if self.loads is not None:
            from welch_sim.model.scene import support_planes
            from welch_sim.surfaces import CupSurfaces

            if len(support_planes(self.plant.model)) > 1:
                self.surfaces = CupSurfaces(self.plant.model, task.n_ticks)
        self.dist = parse_disturbances(s.disturbance, s.source)
        self.events: list = []
        self.first_detachment = None  # (t, leg) of the first cup lost during stance
        self.noise = None
        self.sensing = None
        if s.physics.sensing == "realistic" and self.plant.mode == "physics":
            from welch_sim.sensors import RealisticSensing, twist_drift

            # The support's known orientation to gravity: the at-rest specific force
            # (-g) in the support plane's coordinates, zero on the floor.
            up = -(self.plant.support_rot.T @ np.asarray(self.plant.model.opt.gravity))[:2]
            drift = None
            if s.physics.odometry_slip == "twist":
                drift = twist_drift(self.plant, p.params, up)
            seal_time = None
            if s.physics.odometry_fit == "vacuum":
                from welch_sim.model.params import model_params

                seal_time = model_params(p.params).cup.seal_time
            self.sensing = RealisticSensing(
                p.geom,
                task.ts,
                seed=s.run.seed,
                up_in_plane=up,
                stand_time=s.physics.settle,
                start_heading=float(s.initial.pose[2]),
                drift=drift,
                seal_time=seal_time,
            )
        if self.dist.pose_noise is not None:
            self.noise = PoseNoise(*self.dist.pose_noise, seed=s.run.seed)
        n = task.n_ticks
        self.n = n
        self.rec = {
            f.name: (
                np.full(n, "", dtype=object)
                if f.dtype is object
                else np.zeros((n, *f.shape), dtype=f.dtype)
            )
            for f in RECORD_FIELDS
        }
        # The reference at every control tick and at the end, sampled once (vectorised).
        ref = task.reference
        ticks = task.t0 + np.arange(n + 1) * task.ts
        self.ref_poses = np.array(ref.sample(ticks)[0], dtype=float)
        # The tracking is measured against the scenario's reference; a speed-limited
        # run's controller follows it retimed (controllers/servo.py), the record does not.
        recorded = p.recorded_reference
        self.recorded_ref_poses = self.ref_poses
        if recorded is not None and recorded is not ref:
            self.recorded_ref_poses = np.array(recorded.sample(ticks)[0], dtype=float)
        self._key_points = np.array(task.segmentation.poses, dtype=float)
        # Observations hand out rows of these: read-only, so no controller can alter them.
        self.ref_poses.setflags(write=False)
        self._key_points.setflags(write=False)
        self.k = 0
        self._period = -1
        self._pose_true = None
        self.fell = self.diverged = self.interrupted = False
        self.policy_error: str | None = None
        self._checked = None  # the last action act() checked
        self.timing = {"sense": 0.0, "controller": 0.0, "plant": 0.0, "record": 0.0}
        # Running totals of the monitor's counts (what an environment's info reports).
        self.totals = {"violations": 0, "max_excess": 0.0, "clamps": 0, "detachments": 0}
        self.wall_time_s = 0.0
        self.support_plane = None  # the plane the plant measures in (None: the start's)
        self._speeds_full = None  # the no-load speeds broadcast to the joint rates' shape

    @property
    def physics(self) -> bool:
        return self.plant.mode == "physics"

    @property
    def t(self) -> float:
        """[s] time of the next tick."""
        return self.task.t0 + self.k * self.task.ts

    def start(self) -> Observation | None:
        """Reset the robot to the scenario's start (and install its disturbances); the
        first observation (None if the simulation is already unusable)."""
        s = self.s
        self.plant.reset(np.asarray(s.initial.pose, dtype=float), settle=s.physics.settle)
        self.support_plane = None  # the reset plant measures in the start's frame
        self.monitor.reset()
        if self.loads is not None:
            self.loads.reset()
        if self.physics:
            if self.plant.diverged():  # already while settling: nothing to control
                self.diverged = self.fell = True
                self.events.append((self.t, "simulation diverged while settling"))
                return None
            install_physical(self.plant, self.dist, self.events, self._cup_failure_reaction())
        return self.observe()

    def _cup_failure_reaction(self):
        """The callback that asks the controller for the reaction gait, if any."""
        kind = self.dist.cup_failure_reaction
        request = getattr(self.controller, "request_gait", None)
        if kind is None or request is None:
            return None

        def react(t):
            request(kind, t)
            self.events.append((t, f"cup_failure reaction: {kind} gait from the next period"))

        return react

    def observe(self) -> Observation | None:
        """What the controller sees at the next tick: the plant's measurement with the
        sensing noise, the reference pose and the key point of the task's period."""
        w0 = time.perf_counter()
        t = self.t
        m = self.plant.sense()
        pose = m.pose
        if not (math.isfinite(pose[0]) and math.isfinite(pose[1]) and math.isfinite(pose[2])):
            self.diverged = self.fell = True
            self.events.append((t, "simulation diverged (non-finite pose)"))
            return None
        self._pose_true = pose
        # The controller gets its own copy: what it does to it never reaches the record.
        if self.sensing is not None:  # what the robot estimates from its own sensors
            # stance: cups touching with their valves open (the last tick's commands)
            stance = (m.cups > 0.5) & (np.asarray(self.plant.suction_command) > 0.5)
            pose = self.sensing.pose(pose, m.joints, stance, self.plant.imu_accelerometer())
        z = self.noise(pose) if self.noise is not None else pose.copy()
        if self.k < self.n:
            self.rec["pose_seen"][self.k] = z
        task = self.task
        i, g = task.period_and_gamma(t, self._period)
        self._period = i
        obs = Observation(
            t=t,
            pose=z,
            reference=self.ref_poses[self.k],
            key_point=self._key_points[i + 1],
            period=i,
            gamma=g,
            height=m.height,
            normal=m.normal,
            joints=m.joints,
            joint_velocities=m.joint_velocities,
            cups=m.cups,
        )
        self.timing["sense"] += time.perf_counter() - w0
        return obs

    def reset_controller(self, obs: Observation) -> None:
        """``controller.reset``; a failure is bad input (:class:`PolicyError`)."""
        try:
            self.controller.reset(obs, self.task)
        except Exception as exc:  # noqa: BLE001 - a controller's failure, reported
            raise PolicyError(f"{self.controller_name}: reset() failed: {one_line(exc)}") from None

    def act(self, obs: Observation) -> Action | None:
        """The controller's action, checked (finite, right shapes).

        A failure on the first tick is bad input (:class:`PolicyError`); later it stops
        the run: ``policy_error`` is set and None returned.
        """
        w0 = time.perf_counter()
        try:
            action = checked_action(self.controller.act(obs), self.controller_name)
            self.record_diagnostics(action.diagnostics)
            self._checked = action
        except Exception as exc:  # noqa: BLE001 - a controller's failure, reported
            if isinstance(exc, ControllerError):
                text = str(exc)
            else:
                text = f"{self.controller_name}: act() raised {one_line(exc)}"
                if self.k == 0:
                    text += f" ({_where(exc)})"
            if self.k == 0:
                raise PolicyError(text) from None
            return self.stop_on_policy_error(text)
        self.timing["controller"] += time.perf_counter() - w0
        return action

    def record_diagnostics(self, diag) -> None:
        """Write the diagnostics that name record fields into the next row.

        Raises:
            ControllerError: a value of the wrong shape or type for its field.
        """
        rec, k = self.rec, self.k
        f = value = None
        try:
            for f in _DIAGNOSTIC_FIELDS:
                value = diag.get(f.diagnostic, f.default)
                if f.dtype is object and type(value) is not str:
                    value = str(value)
                rec[f.name][k] = value
        except (TypeError, ValueError):
            raise ControllerError(
                f"{self.controller_name}: diagnostics[{f.diagnostic!r}] must be "
                f"{f.dtype.__name__} of shape {f.shape}, got {short_repr(value, 80)}"
            ) from None

    def stop_on_policy_error(self, text: str) -> None:
        self.policy_error = text
        self.events.append((self.t, f"policy error: {text}"))
        return None

    def apply(self, action: Action) -> bool:
        """Run one tick with ``action``, check and record it; whether the run goes on.

        The action's diagnostics are recorded by :meth:`act` (or
        :meth:`record_diagnostics` for a caller that makes its own actions)."""
        w0 = time.perf_counter()
        t, k = self.t, self.k
        if action is not self._checked:  # nothing unchecked is applied
            action = checked_action(action, self.controller_name)
        ff = self.feedforward
        if ff is not None and ff.first_skip is not None and not self._feedforward_skip_logged:
            self._feedforward_skip_logged = True  # the first skip; summary.json counts them all
            t_skip, why = ff.first_skip
            self.events.append((t_skip, f"stance feedforward skipped ({why}): targets unchanged"))
        if self.latency:  # the action computed latency ticks ago acts now
            self._queue.append(action)
            action = self._queue.popleft() if len(self._queue) > self.latency else hold_action()
        try:
            tick = self.plant.apply(t, action)
        except ControllerError as exc:  # an action this plant cannot apply
            if k == 0:
                raise PolicyError(f"{self.controller_name}: {exc}") from None
            self.stop_on_policy_error(f"{self.controller_name}: {exc}")
            return False
        checks = self.monitor.check(tick.q_steps, tick.suction, tick.contacts)
        if self.loads is not None and tick.sensors is not None:
            self.loads.check(k, tick)
        if self.surfaces is not None:
            self.surfaces.update(t, self.plant.data, tick.suction)
        w1 = time.perf_counter()
        rec = self.rec
        rec["t"][k] = t
        rec["pose"][k] = self._pose_true
        rec["pose_ref"][k] = self.recorded_ref_poses[k]
        rec["period"][k] = self._period
        rec["q"][k] = tick.q_measured
        rec["q_cmd"][k] = tick.q_command
        rec["suction"][k] = tick.suction
        rec["violations"][k] = checks.violations
        rec["max_excess"][k] = checks.max_excess
        rec["clamps"][k] = tick.clamps
        rec["stretch"][k] = checks.max_stretch
        rec["detached"][k] = checks.detached
        if self.prepared.no_load_speeds is not None and tick.qd_steps is not None:
            speed = speed_check(tick.qd_steps, self._no_load_speeds(tick.qd_steps.shape))
            rec["speed_over"][k] = speed.over
            rec["speed_ratio"][k] = speed.max_ratio
        tot = self.totals
        tot["violations"] += checks.violations
        tot["max_excess"] = max(tot["max_excess"], checks.max_excess)
        tot["clamps"] += tick.clamps
        if checks.detached:  # before the count grows: it is the number logged so far
            self._log_detachments(t, checks.detached_legs)
        tot["detachments"] += checks.detached
        self.k = k + 1
        self.timing["plant"] += w1 - w0
        self.timing["record"] += time.perf_counter() - w1
        plane = action.diagnostics.get("support_plane") if action.diagnostics else None
        if plane is not None and plane != self.support_plane:
            self.switch_support(plane, t)
        if self.physics:
            if self.plant.diverged():
                self.diverged = self.fell = True
                self.events.append((t, "simulation diverged (non-finite or unstable state)"))
                return False
            if has_fallen(self.plant, self.s.physics):
                self.fell = True
                self.events.append((t, "robot fell (body height or tilt out of bounds)"))
                return False
        return self.k < self.n

    def _log_detachments(self, t: float, legs) -> None:
        """``events``: each cup lost during stance in the tick at ``t`` (its row in
        timeseries.csv), the first :data:`DETACHMENT_EVENTS` of a run; then one line
        saying that the rest are counted, not listed."""
        if self.first_detachment is None and len(legs):
            self.first_detachment = (float(t), int(legs[0]))
        for logged, leg in enumerate(legs, start=self.totals["detachments"]):
            if logged < DETACHMENT_EVENTS:
                self.events.append((t, f"leg {leg}: cup detached during stance"))
            elif logged == DETACHMENT_EVENTS:
                self.events.append((t, "further cup detachments counted, not listed"))

    def _no_load_speeds(self, shape) -> np.ndarray:
        """The no-load speeds broadcast to the joint rates' ``shape`` (made once per shape:
        :func:`welch_sim.monitor.speed_check` then divides arrays of one shape)."""
        full = self._speeds_full
        if full is None or full.shape != shape:
            full = np.broadcast_to(self.prepared.no_load_speeds, shape).copy()
            self._speeds_full = full
        return full

    def switch_support(self, plane: str, t: float) -> None:
        """Measure in the frame of the scene's plane ``plane`` from the next observation
        on (an action's ``diagnostics["support_plane"]``: the plant's pose, height,
        surface normal and the fall check; welch_sim.plant.PhysicsPlant.set_support_plane).
        A plant or scene without that plane stops the run with a policy error."""
        setter = getattr(self.plant, "set_support_plane", None)
        try:
            if setter is None:
                raise ValueError(f"the {self.plant.mode} plant has one support frame")
            setter(plane)
        except ValueError as exc:
            self.stop_on_policy_error(f"{self.controller_name}: support_plane: {exc}")
            return
        self.support_plane = plane
        self.events.append((t, f"support frame: {plane}"))

    def result(self) -> RunResult:
        k, p, task = self.k, self.prepared, self.task
        if self.loads is not None:
            self.loads.flush()
        rows = {name: val[:k] for name, val in self.rec.items()}
        rows["mpc_status"] = list(rows["mpc_status"])
        return RunResult(
            scenario=self.s,
            segmentation=task.segmentation,
            geom=p.geom,
            period_times=task.period_times,
            region=p.region,
            stride_length=task.stride_length,
            wall_time_s=self.wall_time_s,
            fell=self.fell,
            diverged=self.diverged,
            interrupted=self.interrupted,
            n=k,
            events=self.events,
            timing=self.timing,
            disturbances=self.dist,
            controller=self.controller_name,
            policy_error=self.policy_error,
            servo=p.servo,
            retiming=p.retiming,
            stride_scaled=getattr(getattr(self.controller, "governor", None), "scaled", 0),
            mpc_qp_recoveries=getattr(
                getattr(self.controller, "policy", None), "qp_recoveries", None
            ),
            cups=vac.report() if (vac := getattr(self.plant, "vacuum", None)) is not None else None,
            loads=self.loads,
            surfaces=self.surfaces,
            controller_summary=_controller_summary(self.controller, rows),
            feedforward_counts=(
                None if (ff := self.feedforward) is None else (ff.ticks, ff.skipped)
            ),
            first_detachment=self.first_detachment,
            **rows,
        )


def run_loop(
    s: Scenario,
    plant_factory=None,
    progress=None,
    controller=None,
    on_start=None,
    on_tick=None,
    prepared: Prepared | None = None,
) -> RunResult:
    """Run scenario ``s`` and return its :class:`RunResult` (no files written).

    ``controller`` replaces the scenario's (a :class:`controllers.interface.Controller`;
    tests pass the paper's with faults injected into its MPC). ``progress(t, wall)`` is
    called every control step when given. KeyboardInterrupt stops the loop and returns
    what was recorded, marked ``interrupted``. ``on_start(plant, reference,
    segmentation)`` runs once after the reset; ``on_tick(plant, t)`` after every tick
    (video capture). ``prepared`` is :func:`prepare`'s result when the caller already
    checked the scenario with it.

    Raises:
        PolicyError: the controller failed on its first call (bad input).
    """
    sess = Session(s, prepared=prepared, plant_factory=plant_factory, controller=controller)
    obs = sess.start()
    if on_start is not None:
        on_start(sess.plant, sess.task.reference, sess.task.segmentation)
    ts, t0 = sess.task.ts, sess.task.t0
    start_wall = time.perf_counter()
    try:
        if obs is not None:
            sess.reset_controller(obs)
        while obs is not None and sess.k < sess.n:
            action = sess.act(obs)
            if action is None:
                break
            go_on = sess.apply(action)
            if not (go_on or sess.k == sess.n) or sess.fell or sess.policy_error:
                break  # stopped inside the run: no frame, no progress for this tick
            t_done = sess.t - t0
            if on_tick is not None:
                on_tick(sess.plant, t_done)
            if progress is not None:
                progress(t_done, time.perf_counter() - start_wall)
            if not go_on:
                break
            obs = sess.observe()
    except KeyboardInterrupt:
        sess.interrupted = True
        sess.events.append((t0 + sess.k * ts, "interrupted"))
    sess.wall_time_s = time.perf_counter() - start_wall
    return sess.result()


def _controller_summary(controller, rows) -> dict | None:
    """A plug-in's own figures of the run: its policy's ``run_summary(t, pose)`` (the
    recorded ticks and measured poses), else None."""
    policy = getattr(controller, "policy", controller)
    fn = getattr(policy, "run_summary", None)
    if not callable(fn):
        return None
    try:
        return dict(fn(rows["t"], rows["pose"]))
    except Exception as exc:  # noqa: BLE001 - a plug-in's failure, reported in the summary
        return {"controller_summary_error": one_line(exc)}


def _where(exc: BaseException) -> str:
    """``file:line`` of the innermost frame of a traceback (where a policy failed)."""
    tb = traceback.extract_tb(exc.__traceback__)
    return f"{tb[-1].filename}:{tb[-1].lineno}" if tb else "?"


MIN_PERIOD_S = 0.2  # [s] a last period shorter than this joins the one before


def merge_short_last_period(seg: Segmentation, min_period: float) -> Segmentation:
    """Eq. 18 ends the last period at the trajectory's end, however short that leaves
    it; a tripod cannot swing in a few milliseconds, so a last period shorter than
    ``min_period`` is merged into the one before (its key point P_{n-1} is dropped)."""
    if seg.n_periods < 2 or seg.periods[-1] >= min_period:
        return seg
    times = np.delete(np.asarray(seg.times), -2)
    poses = np.delete(np.asarray(seg.poses), -2, axis=0)
    return Segmentation(
        times=times, poses=poses, periods=np.diff(times), stride_length=seg.stride_length
    )


def has_fallen(plant, physics) -> bool:
    """The body's height or tilt is out of the scenario's fall thresholds (``[physics]
    fall_height_fraction``, ``fall_rise``, ``fall_tilt``)."""
    h = plant.height()
    nominal = plant.geom.height
    return bool(
        h < physics.fall_height_fraction * nominal
        or h > nominal + physics.fall_rise
        or plant.tilt() > physics.fall_tilt
    )


def cup_model_of(s: Scenario, mp) -> str:
    """The run's cup model: ``physics.cup_model``, else the model's ``[cup] model``."""
    return s.physics.cup_model if s.physics.cup_model is not None else mp.cup.model


def odometry_fit_problem(s: Scenario, mp) -> str | None:
    """Why ``s`` may not take its ``physics.odometry_fit`` with the model parameters
    ``mp`` (:func:`check_odometry_fit`), without the file's name; None if it may."""
    ph = s.physics
    if ph.odometry_fit != "vacuum" or ph.sensing != "realistic" or s.run.mode != "physics":
        return None
    cups = cup_model_of(s, mp)
    if cups == "vacuum":
        return None
    if ph.cup_model is not None:
        where = "physics.cup_model"
    else:
        where = f"[cup] model of {params_path(s)}"
    return (
        f'physics.odometry_fit: "vacuum" needs cup model "vacuum" (physics.cup_model, or '
        f'[cup] model of the params file), the run\'s is "{cups}" ({where}); '
        'allowed with it: "equal"'
    )


def check_odometry_fit(s: Scenario, mp) -> None:
    """Refuse ``physics.odometry_fit = "vacuum"`` where the odometry runs (a physics run
    with ``physics.sensing = "realistic"``) with ideal cups (:func:`cup_model_of`), which
    hold at once: the fit's vacuum weights would discount landing cups that hold.

    Raises:
        ScenarioError: naming the scenario file, the key, where the run's cup model is
            set (the params file by name if there) and what it needs.
    """
    why = odometry_fit_problem(s, mp)
    if why is not None:
        raise ScenarioError(f"{s.source}: {why}")


def with_landing_hold(s: Scenario, params) -> Scenario:
    """``gait.landing_hold`` resolved where unset: 0 with ideal cups, with vacuum cups the
    time a sealed cup takes to hold (:func:`welch_sim.vacuum.hold_time`)."""
    gait = s.controller.gait
    if gait.landing_hold is not None:
        return s
    hold = 0.0
    if s.run.mode == "physics":
        from welch_sim.model import params as model_params
        from welch_sim.vacuum import hold_time

        mp = model_params.model_params(params)
        if cup_model_of(s, mp) == "vacuum":
            hold = hold_time(mp.cup)
    gait = dataclasses.replace(gait, landing_hold=hold)
    return dataclasses.replace(s, controller=dataclasses.replace(s.controller, gait=gait))


def default_plant_factory(s: Scenario, geom, params):
    from welch_sim.plant import KinematicPlant, PhysicsPlant

    if s.run.mode == "kinematic":
        return KinematicPlant(geom, s.controller.ts)
    from welch_sim.model import params as model_params

    mp = model_params.model_params(params)
    servo = mp.actuator.joint_speeds if s.physics.servo_model == "speed_limited" else None
    cup_model = cup_model_of(s, mp)
    plant = PhysicsPlant(
        geom,
        s.controller.ts,
        s.run.scene,
        s.physics.timestep,
        params=params,
        servo_speeds=servo,
        cup_model=cup_model,
    )
    from welch_sim.loads import configure_plant

    configure_plant(plant, s.physics)
    return plant
