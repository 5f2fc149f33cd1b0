"""The closed loop of Fig. 5 and the scenario runner that records its outputs.

reference -> segmentation (Eq. 17-18) -> reference stride (Eq. 19 common or Eq. 20
replanned) -> MPC (Eq. 13-15) -> u = u_r + upsilon* -> tripod gait -> IK -> joint
targets + cup commands -> plant -> measured pose -> back.

Decisions (see README):

* The stride correction upsilon_{k-1} is reset to zero at the start of every stride
  period. The replanned reference stride of Eq. 20 already starts from the measured
  pose; carrying the previous period's correction over would count it twice.
* The MPC runs every ``ts``; the physics plant asks the gait once per control period
  (for its end, with the same stride) and ramps the servo targets over the physics
  steps inside it (:meth:`welch_sim.plant.PhysicsPlant.advance`).
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from controllers.exceptions import WelchError
from controllers.feasible import FeasibleRegion
from controllers.gait import GaitConfig, TripodGait
from controllers.geometry import RobotGeometry
from controllers.limb import LimbBounds, PeriodLimbKernel
from controllers.mpc import MpcConfig, StrideMpc
from controllers.params import load_params
from controllers.planning import Segmentation, segment
from controllers.references import reference_from_config
from controllers.stride import gamma_b, wrap_angle
from welch_sim.disturbances import PoseNoise, install_physical, parse_disturbances
from welch_sim.exceptions import ScenarioError
from welch_sim.scenario import Scenario


@dataclasses.dataclass
class RunResult:
    """Everything a run produced, as arrays (one row per control step)."""

    scenario: Scenario
    t: np.ndarray  # (n,) [s]
    pose: np.ndarray  # (n, 3) measured
    pose_ref: np.ndarray  # (n, 3)
    u: np.ndarray  # (n, 3) applied stride
    u_ref: np.ndarray  # (n, 3) reference stride of the current period
    period: np.ndarray  # (n,) int
    mpc_iters: np.ndarray  # (n,) int
    mpc_status: list  # (n,) str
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
    segmentation: object
    geom: RobotGeometry  # the geometry (and joint ranges) of this run
    period_times: np.ndarray  # (n_periods + 1,) [s] period boundaries on the tick grid
    region: object
    stride_length: float
    wall_time_s: float
    fell: bool
    diverged: bool
    interrupted: bool
    n: int  # rows filled
    events: list  # (t, text) disturbances and notes
    disturbances: object  # welch_sim.disturbances.Disturbances
    timing: dict  # seconds per stage


def make_geometry(s: Scenario) -> tuple[RobotGeometry, object]:
    params = load_params(s.physics.params) if s.physics.params else load_params()
    return RobotGeometry.from_params(params), params


def make_controller(s: Scenario, geom: RobotGeometry) -> StrideMpc:
    c = s.controller
    cfg = MpcConfig(
        ts=c.ts,
        n_p=c.n_p,
        n_c=c.n_c,
        q_weight=tuple(c.q_weight),
        r_weight=tuple(c.r_weight),
        limb_constraints=c.limb_constraints,
        stretch_margin=c.stretch_margin,
        yaw_margin=c.yaw_margin,
    )
    return StrideMpc(geom, cfg)


def make_gait(s: Scenario, geom: RobotGeometry) -> TripodGait:
    kw = {}
    if s.gait.lift_height is not None:
        kw["lift_height"] = s.gait.lift_height
    for key in ("suction_lead", "suction_engage", "press_depth", "surface_legs"):
        value = getattr(s.gait, key)
        if value is not None:
            kw[key] = value
    try:
        cfg = GaitConfig(**kw)
    except WelchError as exc:
        raise ScenarioError(f"{s.source}: [gait]: {exc}") from None
    return TripodGait(geom, cfg)


def reference_stride_length(s: Scenario, geom: RobotGeometry):
    """Eq. 16 mean stride of the feasible region (the MPC's margins included)."""
    c = s.controller
    bounds = LimbBounds.from_geometry(
        geom, stretch_max=geom.s_hor_max - c.stretch_margin, yaw_margin=c.yaw_margin
    )
    region = FeasibleRegion.compute(geom, bounds)
    length = c.reference_stride_m if c.reference_stride_m is not None else region.mean_stride
    return region, float(length)


def prepare(s: Scenario) -> dict:
    """Everything a run needs before the robot moves; raises on bad input.

    Builds the geometry, the reference, the segmentation on the tick grid and the gait,
    and checks them against the run, so that bad input is reported before any output
    is written (:func:`welch_sim.app.run_scenario` calls it first).
    """
    ts = s.controller.ts
    geom, params = make_geometry(s)
    reference = reference_from_config(
        s.reference, base_dir=s.base_dir, source=f"{s.source}: reference"
    )
    duration = s.run.duration if s.run.duration is not None else reference.t_end - reference.t_start
    t0 = reference.t_start
    if t0 + duration > reference.t_end + 1e-9:
        raise ScenarioError(
            f"{s.source}: run.duration: must be <= the reference's length "
            f"{reference.t_end - t0:.3f} s, got {duration}"
        )
    region, stride_len = reference_stride_length(s, geom)
    gait = make_gait(s, geom)
    gait_min = 2.0 * gait.config.suction_engage + ts  # both tripods swing, cups overlap
    seg = merge_short_last_period(
        segment(reference, stride_len, dt=ts), max(MIN_PERIOD_S, gait_min)
    )
    # Stride periods start and end on control ticks: the MPC and the plant act at ticks,
    # so a period boundary between two ticks is moved to the nearest one (<= ts / 2).
    n_periods = len(seg.periods)
    tick_times = t0 + np.round((np.asarray(seg.times, dtype=float) - t0) / ts) * ts
    tick_times = np.maximum.accumulate(tick_times)
    for j in range(1, len(tick_times)):  # every period at least one tick long
        tick_times[j] = max(tick_times[j], tick_times[j - 1] + ts)
    shortest = float(np.min(np.diff(tick_times)))
    if shortest < gait_min - 1e-9:
        raise ScenarioError(
            f"{s.source}: reference: a stride period of {shortest:.3f} s is too short for "
            f"the tripod gait; allowed >= {gait_min:.3f} s (2 gait.suction_engage + ts): "
            "slow the reference down or lower gait.suction_engage"
        )
    if duration < ts - 1e-12:
        raise ScenarioError(
            f"{s.source}: run.duration: must be >= controller.ts = {ts} s, got {duration}"
        )
    return {
        "geom": geom,
        "params": params,
        "reference": reference,
        "duration": duration,
        "t0": t0,
        "region": region,
        "stride_len": stride_len,
        "gait": gait,
        "seg": seg,
        "n_periods": n_periods,
        "tick_times": tick_times,
    }


def run_loop(
    s: Scenario,
    plant_factory=None,
    progress=None,
    controller=None,
    on_start=None,
    on_tick=None,
    prepared: dict | None = None,
) -> RunResult:
    """Run scenario ``s`` and return its :class:`RunResult` (no files written).

    ``progress(t, wall)`` is called every control step when given. ``controller``
    replaces the MPC (fault injection in tests). KeyboardInterrupt stops the loop and
    returns what was recorded, marked ``interrupted``. ``on_start(plant, reference,
    segmentation)`` runs once after the reset; ``on_tick(plant, t)`` after every tick
    (video capture). ``prepared`` is :func:`prepare`'s result when the caller already
    checked the scenario with it (it holds the run's gait, so use it for one run only).
    """
    p = prepared if prepared is not None else prepare(s)
    geom, params, reference = p["geom"], p["params"], p["reference"]
    duration, t0, region, stride_len = p["duration"], p["t0"], p["region"], p["stride_len"]
    gait, seg, n_periods, tick_times = p["gait"], p["seg"], p["n_periods"], p["tick_times"]
    ts = s.controller.ts
    mpc = controller if controller is not None else make_controller(s, geom)
    if plant_factory is None:
        plant_factory = default_plant_factory
    plant = plant_factory(s, geom, params)
    plant.reset(np.asarray(s.initial.pose, dtype=float), settle=s.physics.settle)
    dist = parse_disturbances(s.disturbance, s.source)
    events: list = []
    noise = None
    if dist.pose_noise is not None:
        noise = PoseNoise(*dist.pose_noise, seed=s.run.seed)
    if plant.mode == "physics":
        install_physical(plant, dist, events)

    if on_start is not None:
        on_start(plant, reference, seg)
    n = int(round(duration / ts))
    rec = _allocate(n)
    # The reference at every control tick, sampled once (the references are vectorised).
    ref_poses = np.asarray(reference.sample(t0 + np.arange(n) * ts)[0], dtype=float)
    timing = {"mpc": 0.0, "plant": 0.0, "record": 0.0}
    period_i = -1
    u_r = np.zeros(3)
    upsilon = np.zeros(3)
    start_wall = time.perf_counter()
    fell = diverged = interrupted = False
    k = 0
    tp_start, tp_len = t0, 1.0

    def gamma_fn(tt):
        return gamma_b(tt - tp_start, tp_len)

    try:
        for k in range(n):
            t = t0 + k * ts
            z_true = plant.pose()
            if not (
                math.isfinite(z_true[0]) and math.isfinite(z_true[1]) and math.isfinite(z_true[2])
            ):
                diverged = fell = True
                events.append((t, "simulation diverged (non-finite pose)"))
                break
            z = noise(z_true) if noise is not None else z_true  # what the controller sees
            # The period of this tick (periods only move forward: no search needed).
            i = max(period_i, 0)
            while i < n_periods - 1 and tick_times[i + 1] <= t + 0.5 * ts:
                i += 1
            if i != period_i:
                period_i = i
                tp_start = float(tick_times[i])
                tp_len = float(tick_times[i + 1] - tick_times[i])
                if s.controller.reference_stride == "common":
                    u_r = np.asarray(seg.common_stride(i), dtype=float)
                else:
                    u_r = np.asarray(seg.replanned_stride(i, z, stride_len), dtype=float)
                upsilon = np.zeros(3)
                gait.start_period(tp_start, tp_len, z)
            g, gd = gamma_fn(t)
            z_ref = ref_poses[k]
            xi = z - z_ref
            xi[2] = wrap_angle(xi[2])
            w0 = time.perf_counter()
            limb = None
            if s.controller.limb_model == "period_state":
                limb = PeriodLimbKernel(geom, gait.limb_state(t))
            res = mpc.step(xi, z_ref, u_r, float(g), float(gd), upsilon, limb=limb)
            w1 = time.perf_counter()
            upsilon = np.asarray(res.upsilon, dtype=float)
            u = np.asarray(res.u, dtype=float)
            tick = plant.advance(t, u, gait, gamma_fn)
            w2 = time.perf_counter()
            _store(rec, k, t, z_true, z_ref, u, u_r, i, res, tick)
            timing["mpc"] += w1 - w0
            timing["plant"] += w2 - w1
            timing["record"] += time.perf_counter() - w2
            if plant.mode == "physics":
                if plant.diverged():
                    diverged = fell = True
                    events.append((t, "simulation diverged (non-finite or unstable state)"))
                    k += 1
                    break
                if _has_fallen(plant, s):
                    fell = True
                    events.append((t, "robot fell (body height or tilt out of bounds)"))
                    k += 1
                    break
            if on_tick is not None:
                on_tick(plant, t + ts - t0)
            if progress is not None:
                progress(t + ts - t0, time.perf_counter() - start_wall)
        else:
            k = n
    except KeyboardInterrupt:
        interrupted = True
        events.append((t0 + k * ts, "interrupted"))
    wall = time.perf_counter() - start_wall
    return RunResult(
        scenario=s,
        segmentation=seg,
        geom=geom,
        period_times=tick_times,
        region=region,
        stride_length=stride_len,
        wall_time_s=wall,
        fell=fell,
        diverged=diverged,
        interrupted=interrupted,
        n=k,
        events=events,
        timing=timing,
        disturbances=dist,
        **{key: (val[:k] if isinstance(val, np.ndarray) else val[:k]) for key, val in rec.items()},
    )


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


def _has_fallen(plant, s: Scenario) -> bool:
    h = plant.height()
    return bool(h < 0.5 * plant.geom.height or h > plant.geom.height + 0.15 or plant.tilt() > 0.6)


def default_plant_factory(s: Scenario, geom, params):
    from welch_sim.plant import KinematicPlant, PhysicsPlant

    if s.run.mode == "kinematic":
        return KinematicPlant(geom, s.controller.ts)
    return PhysicsPlant(geom, s.controller.ts, s.run.scene, s.physics.timestep, params=params)


def _allocate(n: int) -> dict:
    return {
        "t": np.zeros(n),
        "pose": np.zeros((n, 3)),
        "pose_ref": np.zeros((n, 3)),
        "u": np.zeros((n, 3)),
        "u_ref": np.zeros((n, 3)),
        "period": np.zeros(n, dtype=int),
        "mpc_iters": np.zeros(n, dtype=int),
        "mpc_status": [""] * n,
        "mpc_ms": np.zeros(n),
        "mpc_fallback": np.zeros(n, dtype=bool),
        "q": np.zeros((n, 6, 4)),
        "q_cmd": np.zeros((n, 6, 4)),
        "suction": np.zeros((n, 6)),
        "violations": np.zeros(n, dtype=int),
        "max_excess": np.zeros(n),
        "clamps": np.zeros(n, dtype=int),
        "stretch": np.zeros(n),
        "detached": np.zeros(n, dtype=int),
        "unreachable": np.zeros(n, dtype=int),
    }


def _store(rec, k, t, z, z_ref, u, u_r, i, res, tick) -> None:
    rec["t"][k] = t
    rec["pose"][k] = z
    rec["pose_ref"][k] = z_ref
    rec["u"][k] = u
    rec["u_ref"][k] = u_r
    rec["period"][k] = i
    rec["mpc_iters"][k] = res.sqp_iters
    rec["mpc_status"][k] = res.status
    rec["mpc_ms"][k] = res.solve_ms
    rec["mpc_fallback"][k] = res.fallback
    rec["q"][k] = tick.q_measured
    rec["q_cmd"][k] = tick.q_command
    rec["suction"][k] = tick.suction
    rec["violations"][k] = tick.violations
    rec["max_excess"][k] = tick.max_excess
    rec["clamps"][k] = tick.clamps
    rec["stretch"][k] = tick.max_stretch
    rec["detached"][k] = tick.detached
    rec["unreachable"][k] = tick.unreachable
