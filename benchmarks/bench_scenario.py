"""Benchmark of whole scenario runs: wall time, real-time factor and where the time goes.

Runs ``paper_kinematic`` (50 s of the paper's reference, Eq. 3 plant) and ``paper`` in
physics mode without video (50 s on the floor), the latter also with ``[physics]
link_collisions = true`` (the links' collision geoms on), ``REPEATS`` times each through
:func:`welch_sim.runner.run_loop` and reports the median. ``wall_s`` is the whole call
(model loading, reference segmentation, the 0.5 s physics settle and the loop);
``loop_s`` is the control loop alone (``RunResult.wall_time_s``). The real-time
factor is simulated time over ``wall_s`` (and over ``loop_s``).

The time is split by stage with timers put around the calls from outside (a custom
``plant_factory`` and a timed ``TripodGait.step``; neither the plant nor the runner is
changed): ``sense`` (the plant's measurement and the observation), the controller's
``act`` split into ``mpc`` (``StrideMpc.step``, from its own ``mpc_ms``), ``gait_ik``
(``TripodGait.step``: the gait and the closed-form IK) and ``controller_other`` (task
periods, the limb kernel, the action check), the plant's ``apply`` split into
``physics_step`` (``mujoco.mj_step``), the load monitor's recording and its chunked
computation (``LoadMonitor.check``, timed on the class) split into
``loads_leg_clearance`` (the adjacent legs' clearance at each tick end,
``controllers.statics.adjacent_leg_separation``) and ``loads_other``, and
``plant_other`` (the safety clamp, the ramp, the copies of every physics step's state,
the monitor's limit, stretch, speed and detachment checks, the fall check, the kinematic
plant's Eq. 3 step), and ``record``; ``setup`` is ``wall_s`` minus the loop. The timers
cost about 0.1 us per call.

``mj_step_variants`` times ``mj_step`` from one mid-walk state (3 s into ``paper``)
with the model's solver options as shipped (pyramidal cones, cups at condim 3, noslip)
and with some changed (no noslip pass, elliptic cones, the cups at condim 6 with
elliptic cones as the model had before, the joints' dry friction off, the links'
collisions on): what a change
of those options would cost or save per step. The changed options alter the contact
dynamics, so they are measurements for a decision, not settings to take over without
re-checking the physics tests.

Then one cProfile of ``paper_kinematic`` (50 s) and of a 10 s physics run (the profiler
slows Python code about 2x, so only the ranking and the shares matter), the top
functions by own time and by cumulative time, and the cost of writing the outputs
(CSV, summary, plots) of the kinematic run. Results go to
``benchmarks/results/scenario.json``.
"""

from __future__ import annotations

import cProfile
import json
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MUJOCO_GL", "egl")

from _args import parse_no_options  # noqa: E402

from controllers.gait import TripodGait  # noqa: E402
from welch_sim import loads as loads_module  # noqa: E402
from welch_sim.loads import LoadMonitor, set_link_collisions  # noqa: E402
from welch_sim.runner import default_plant_factory, run_loop  # noqa: E402
from welch_sim.scenario import load_scenario, with_overrides  # noqa: E402

REPEATS = 3
PROFILE_PHYSICS_S = 10.0  # [s] simulated time of the profiled physics run
TOP = 10
RESULT = ROOT / "benchmarks" / "results" / "scenario.json"


class _Timers:
    """Seconds spent in the gait/IK, in ``mj_step`` and in the load monitor (its leg
    clearance apart), collected around the calls."""

    def __init__(self):
        self.gait = 0.0
        self.step = 0.0
        self.loads = 0.0
        self.clearance = 0.0
        self.in_loads = False  # inside LoadMonitor.check (the loop's share of the loads)


class _TimedMujoco:
    def __init__(self, mj, timers):
        self._mj, self._t = mj, timers

    def mj_step(self, *args, **kwargs):
        t0 = time.perf_counter()
        self._mj.mj_step(*args, **kwargs)
        self._t.step += time.perf_counter() - t0

    def __getattr__(self, name):
        return getattr(self._mj, name)


def timed_plant_factory(timers):
    """A ``plant_factory`` whose plant times its ``mj_step`` calls into ``timers``."""

    def factory(s, geom, params):
        plant = default_plant_factory(s, geom, params)
        if hasattr(plant, "mj"):
            plant.reset = _untimed_reset(plant)
            plant.mj = _TimedMujoco(plant.mj, timers)
        return plant

    return factory


def _untimed_reset(plant):
    """The reset's settle steps are set-up, not loop time: run them on the real module."""
    reset = plant.reset

    def untimed(*args, **kwargs):
        timed, plant.mj = plant.mj, getattr(plant.mj, "_mj", plant.mj)
        try:
            reset(*args, **kwargs)
        finally:
            plant.mj = timed

    return untimed


def timed_run(s):
    """One run with the gait (``TripodGait.step``, wrapped on the class for the run) and
    ``mj_step`` timed; the other stages from the runner's own ``RunResult.timing``."""
    timers = _Timers()
    step = TripodGait.step

    def timed_step(self, *args, **kwargs):
        t0 = time.perf_counter()
        out = step(self, *args, **kwargs)
        timers.gait += time.perf_counter() - t0
        return out

    check = LoadMonitor.check
    separation = loads_module.adjacent_leg_separation

    def timed_check(self, *args, **kwargs):
        timers.in_loads = True
        t0 = time.perf_counter()
        try:
            return check(self, *args, **kwargs)
        finally:
            timers.loads += time.perf_counter() - t0
            timers.in_loads = False

    def timed_separation(*args, **kwargs):
        t0 = time.perf_counter()
        out = separation(*args, **kwargs)
        if timers.in_loads:  # the final flush after the loop is not loop time
            timers.clearance += time.perf_counter() - t0
        return out

    TripodGait.step = timed_step
    LoadMonitor.check = timed_check
    loads_module.adjacent_leg_separation = timed_separation
    try:
        t0 = time.perf_counter()
        res = run_loop(s, plant_factory=timed_plant_factory(timers))
        wall = time.perf_counter() - t0
    finally:
        TripodGait.step = step
        LoadMonitor.check = check
        loads_module.adjacent_leg_separation = separation
    sim = res.n * s.controller.ts
    mpc = float(np.sum(res.mpc_ms)) * 1e-3
    tm = res.timing
    stages = {
        "sense": tm["sense"],
        "mpc": mpc,
        "gait_ik": timers.gait,
        "controller_other": tm["controller"] - mpc - timers.gait,
        "physics_step": timers.step,
        "loads_leg_clearance": timers.clearance,
        "loads_other": timers.loads - timers.clearance,
        "plant_other": tm["plant"] - timers.step - timers.loads,
        "record": tm["record"],
        "loop_other": res.wall_time_s - sum(tm.values()),
        "setup": wall - res.wall_time_s,
    }
    return {"wall_s": wall, "loop_s": res.wall_time_s, "sim_s": sim, "stages": stages}, res


def bench(name, s):
    runs = []
    res = None
    for _ in range(REPEATS):
        r, res = timed_run(s)
        runs.append(r)
    walls = [r["wall_s"] for r in runs]
    med = int(np.argsort(walls)[len(walls) // 2])
    m = runs[med]
    out = {
        "scenario": s.name,
        "mode": s.run.mode,
        "sim_s": m["sim_s"],
        "repeats": REPEATS,
        "wall_s_median": float(np.median(walls)),
        "wall_s_per_run": walls,
        "loop_s_median": float(np.median([r["loop_s"] for r in runs])),
        "real_time_factor": m["sim_s"] / float(np.median(walls)),
        "real_time_factor_loop": m["sim_s"] / float(np.median([r["loop_s"] for r in runs])),
        "stages_s_of_median_run": m["stages"],
        "stages_share_of_median_run": {k: v / m["wall_s"] for k, v in m["stages"].items()},
        "steps_per_s": {
            "control_ticks": res.n / m["loop_s"],
        },
        "mpc_ms_median": float(np.median(res.mpc_ms)),
        "fell": bool(res.fell),
    }
    return out, res


def mj_step_variants(phys, steps=200):
    """ms per ``mj_step`` from a mid-walk state, as shipped and with solver options changed."""
    import mujoco

    held = {}

    def factory(s, geom, params):
        held["plant"] = default_plant_factory(s, geom, params)
        return held["plant"]

    run_loop(with_overrides(phys, run={"duration": 3.0}), plant_factory=factory)
    m, d0 = held["plant"].model, held["plant"].data
    cups = [m.geom(f"leg{j}_cup_collision").id for j in range(1, 7)]
    shipped = {
        "noslip_iterations": int(m.opt.noslip_iterations),
        "cone": int(m.opt.cone),
        "cup_condim": int(m.geom_condim[cups[0]]),
        "disableflags": int(m.opt.disableflags),
    }

    def opt(**kw):
        def apply(mm):
            for k, v in kw.items():
                setattr(mm.opt, k, v)

        return apply

    def cup_condim(n):
        def apply(mm):
            mm.geom_condim[cups] = n

        return apply

    variants = {
        "as_shipped": lambda mm: None,
        "noslip_iterations_0": opt(noslip_iterations=0),
        "elliptic_cone": opt(cone=int(mujoco.mjtCone.mjCONE_ELLIPTIC)),
        "cup_condim_6_elliptic": lambda mm: (
            cup_condim(6)(mm),
            opt(cone=int(mujoco.mjtCone.mjCONE_ELLIPTIC))(mm),
        ),
        "joint_frictionloss_off": opt(
            disableflags=shipped["disableflags"] | int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
        ),
        "link_collisions_on": lambda mm: set_link_collisions(mm, True),
    }
    out = {"shipped_options": shipped, "contacts_at_state": int(d0.ncon)}
    for name, change in variants.items():
        change(m)
        d = mujoco.MjData(m)
        best = float("inf")
        for _ in range(3):
            mujoco.mj_copyData(d, m, d0)
            t0 = time.perf_counter()
            mujoco.mj_step(m, d, nstep=steps)
            best = min(best, (time.perf_counter() - t0) / steps * 1e3)
        out[name] = {"ms_per_step": best, "solver_iterations_last": int(d.solver_niter[0])}
        m.opt.noslip_iterations = shipped["noslip_iterations"]
        m.opt.cone = shipped["cone"]
        m.opt.disableflags = shipped["disableflags"]
        m.geom_condim[cups] = shipped["cup_condim"]
        set_link_collisions(m, phys.physics.link_collisions)
    return out


def profile(s, top=TOP):
    """cProfile of one run: the top functions by own time and by cumulative time."""
    pr = cProfile.Profile()
    t0 = time.perf_counter()
    pr.enable()
    run_loop(s)
    pr.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(pr)
    rows = []
    for (file, line, func), (_cc, nc, tt, ct, _) in st.stats.items():
        short = f"{Path(file).parent.name}/{Path(file).name}:{line}({func})" if line else func
        rows.append({"function": short, "calls": nc, "tottime_s": tt, "cumtime_s": ct})

    def pick(key):
        return [
            {**r, "tottime_s": round(r["tottime_s"], 4), "cumtime_s": round(r["cumtime_s"], 4)}
            for r in sorted(rows, key=lambda r: -r[key])[:top]
        ]

    return {
        "scenario": s.name,
        "mode": s.run.mode,
        "sim_s": s.run.duration,
        "wall_s_profiled": wall,
        "top_by_tottime": pick("tottime_s"),
        "top_by_cumtime": pick("cumtime_s"),
    }


def output_costs(res):
    """Seconds to write a run's outputs (the parts of ``run_scenario`` after the loop)."""
    from welch_sim import outputs
    from welch_sim.metrics import summarize
    from welch_sim.plots import plot_all

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t = {}
        t0 = time.perf_counter()
        summary = summarize(res)
        t["summarize"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        outputs.write_timeseries(res, tmp / "timeseries.csv")
        t["timeseries_csv"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        outputs.write_periods(res, tmp / "periods.csv")
        outputs.write_summary(summary, tmp / "summary.json")
        t["periods_and_summary"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        plot_all(res, tmp)
        t["plots"] = time.perf_counter() - t0
    return t


def main(argv: list[str] | None = None) -> int:
    parse_no_options(__doc__, argv)  # no options: --help says what it does and writes
    t_start = time.perf_counter()
    kin = load_scenario("paper_kinematic")
    phys = with_overrides(load_scenario("paper"), run={"mode": "physics", "video": False})
    run_loop(with_overrides(kin, run={"duration": 1.0}))  # imports and first-call costs
    results = {}
    results["paper_kinematic"], kin_res = bench("paper_kinematic", kin)
    results["paper_physics"], _ = bench("paper_physics", phys)
    links = with_overrides(phys, physics={"link_collisions": True})
    results["paper_physics_link_collisions"], _ = bench("paper_physics_link_collisions", links)
    targets = {
        "paper_kinematic_wall_s_max": 2.0,
        "paper_kinematic_met": results["paper_kinematic"]["wall_s_median"] <= 2.0,
        # >= 10x: the floor the controller interface must keep; 15x: the earlier goal,
        # out of reach without the changes the docs/performance.md lists.
        "paper_physics_real_time_factor_min": 10.0,
        "paper_physics_met": results["paper_physics"]["real_time_factor"] >= 10.0,
        "paper_physics_15x_met": results["paper_physics"]["real_time_factor"] >= 15.0,
        "paper_physics_link_collisions_met": (
            results["paper_physics_link_collisions"]["real_time_factor"] >= 10.0
        ),
    }
    prof = {
        "paper_kinematic": profile(kin),
        "physics_10s": profile(with_overrides(phys, run={"duration": PROFILE_PHYSICS_S})),
    }
    out = {
        "machine": {"cpus": os.cpu_count(), "load_avg_1min_at_start": os.getloadavg()[0]},
        "runs": results,
        "targets": targets,
        "output_writing_s_paper_kinematic": output_costs(kin_res),
        "mj_step_variants": mj_step_variants(phys),
        "profile": prof,
        "wall_s": time.perf_counter() - t_start,
    }
    RESULT.parent.mkdir(parents=True, exist_ok=True)
    RESULT.write_text(json.dumps(out, indent=2) + "\n")

    print(f"{'run':<16} {'sim s':>6} {'wall s':>7} {'loop s':>7} {'RTF':>6}  stage split [s]")
    for name, r in results.items():
        split = ", ".join(f"{k} {v:.2f}" for k, v in r["stages_s_of_median_run"].items())
        print(
            f"{name:<16} {r['sim_s']:6.1f} {r['wall_s_median']:7.2f} {r['loop_s_median']:7.2f} "
            f"{r['real_time_factor']:6.1f}  {split}"
        )
    print(
        f"targets: kinematic <= 2 s: {targets['paper_kinematic_met']}; "
        f"physics >= 10x: {targets['paper_physics_met']}"
    )
    print("\nmj_step from a mid-walk state [ms]:")
    for name, v in out["mj_step_variants"].items():
        if isinstance(v, dict) and "ms_per_step" in v:
            print(f"  {name:<24} {v['ms_per_step']:.3f}")
    for name, p in prof.items():
        print(f"\nprofile {name} ({p['wall_s_profiled']:.1f} s profiled), top by own time:")
        for r in p["top_by_tottime"]:
            print(
                f"  {r['tottime_s']:7.3f} own {r['cumtime_s']:7.3f} cum {r['calls']:>8}  "
                f"{r['function']}"
            )
    print(f"-> {RESULT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
