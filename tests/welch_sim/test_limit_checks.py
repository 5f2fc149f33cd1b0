"""The checks the joint-limit guarantee rests on, against what the tests count themselves.

* The monitor counts a violation at *every* physics step, not only at a tick's end: a
  physics run where the test pushes joints past their limits between two tick ends
  (by moving ``qpos`` inside the tick) and records the joints after every physics step
  itself; the run's counts must equal the test's.
* Every joint at its limits +- 0.01 rad: flagged outside, not inside, by the plants, the
  monitor and the safety clamp, with the ranges read from ``models/welch/params.toml``
  here (not through the code under test).
* The CSV's measured joint columns hold the measured joints, its ``_cmd`` columns the
  commands (they differ in physics).
"""

from __future__ import annotations

import csv
import tomllib
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from controllers.baselines import HoldHome
from controllers.geometry import RobotGeometry
from controllers.interface import Action
from welch_sim.metrics import summarize
from welch_sim.monitor import LIMIT_TOLERANCE, Monitor
from welch_sim.outputs import write_timeseries
from welch_sim.plant import KinematicPlant, PhysicsPlant
from welch_sim.runner import default_plant_factory, run_loop
from welch_sim.scenario import load_scenario, with_overrides

REPO = Path(__file__).resolve().parents[2]
_JOINTS = tomllib.loads((REPO / "models" / "welch" / "params.toml").read_text())["joints"]
LO = np.array([_JOINTS[f"q{k}_range"][0] for k in range(1, 5)])
HI = np.array([_JOINTS[f"q{k}_range"][1] for k in range(1, 5)])
GEOM = RobotGeometry.from_params()
TS = 0.01
TIMESTEP = 0.002
NSUB = 5  # physics steps per control tick (ts / timestep)


def _short_physics(duration: float, **changes):
    return with_overrides(
        load_scenario("paper"),
        run={"duration": duration, "video": False, "settle_time": 0.0},
        physics={"settle": 0.1, "timestep": TIMESTEP},
        **changes,
    )


# (first global physics step, number of steps, joint, value): a joint moved past a limit
# for some steps inside a tick and put back. None of these span a tick's last step only.
PERTURBATIONS = [
    (17, 1, "leg1_q1", HI[0] + 0.05),  # tick 3, step 2
    (31, 2, "leg4_q3", LO[2] - 0.04),  # tick 6, steps 1-2
    (52, 1, "leg2_q4", HI[3] + 0.03),  # tick 10, step 2
    (64, 1, "leg6_q3", HI[2] + 0.02),  # tick 12, the tick's last step
    (78, 3, "leg5_q2", LO[1] - 0.06),  # tick 15, steps 3-4 and tick 16, step 0
]
N_TICKS = 20


@pytest.fixture(scope="module")
def perturbed_run():
    """A physics run holding the home posture, its joints pushed out of range mid-tick.

    Returns the run and the measured joints after every physics step, recorded by the
    test's own hook (which runs before every step, so it sees the state after the step
    before; the state after the last step is read from the plant at the end).
    """
    seen = []
    plants = []

    def factory(s, geom, params):
        plant = default_plant_factory(s, geom, params)
        m = plant.model
        adr = {name: int(m.joint(name).qposadr[0]) for *_, name, _ in PERTURBATIONS}
        leg_adr = [
            int(m.joint(f"leg{j}_q{k}").qposadr[0]) for j in range(1, 7) for k in (1, 2, 3, 4)
        ]
        state = {"n": 0, "saved": {}}

        def record(p, t):
            seen.append(p.data.qpos[leg_adr].reshape(6, 4).copy())

        def perturb(p, t):
            n = state["n"]
            state["n"] = n + 1
            qpos = p.data.qpos
            for first, count, name, value in PERTURBATIONS:
                a = adr[name]
                if n == first:
                    state["saved"][name] = float(qpos[a])
                if first <= n < first + count:
                    qpos[a] = value
                elif n == first + count:
                    qpos[a] = state["saved"][name]

        plant.disturbance_hooks += [record, perturb]
        plants.append((plant, leg_adr))
        return plant

    r = run_loop(_short_physics(N_TICKS * TS), plant_factory=factory, controller=HoldHome())
    plant, leg_adr = plants[0]
    steps = np.array(seen[1:] + [plant.data.qpos[leg_adr].reshape(6, 4).copy()])
    return r, steps


def test_violations_are_counted_at_every_physics_step(perturbed_run):
    r, steps = perturbed_run
    assert r.n == N_TICKS and not r.fell and not r.diverged
    assert steps.shape == (N_TICKS * NSUB, 6, 4)
    # The test's own count over every physics step, with the ranges of params.toml.
    excess = np.maximum(steps - HI, 0.0) + np.maximum(LO - steps, 0.0)
    per_step = (excess > LIMIT_TOLERANCE).reshape(N_TICKS, NSUB, 6, 4)
    want = per_step.sum(axis=(1, 2, 3))
    want_max = excess.reshape(N_TICKS, NSUB * 24).max(axis=1)
    # The perturbations really are out of range between tick ends: a count at the
    # ticks' last steps alone would miss most of them.
    assert want.sum() >= 7
    assert per_step[:, -1].sum() < want.sum() - 3
    assert want_max.max() > 0.03
    assert r.violations.tolist() == want.tolist()
    assert np.allclose(r.max_excess, want_max, rtol=0.0, atol=1e-12)
    m = summarize(r)
    assert m["joint_limit_violations"] == int(want.sum())
    assert m["max_joint_limit_excess_rad"] == pytest.approx(float(want_max.max()), abs=1e-12)


def test_the_run_records_the_measured_joints_of_each_tick_end(perturbed_run):
    r, steps = perturbed_run
    ends = steps.reshape(N_TICKS, NSUB, 6, 4)[:, -1]
    assert np.array_equal(r.q, ends)


def test_the_csv_holds_measured_and_commanded_joints_in_their_columns(tmp_path):
    """A short physics run of the paper's controller: the CSV against the run's arrays."""
    r = run_loop(_short_physics(0.3))
    assert r.n == 30
    # In physics the servos lag their targets: the two sets of columns differ.
    assert np.max(np.abs(r.q - r.q_cmd)) > 1e-3
    path = tmp_path / "timeseries.csv"
    write_timeseries(r, path)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == r.n
    names = [(j, k, f"leg{j + 1}_q{k + 1}") for j in range(6) for k in range(4)]
    measured = np.array([[float(row[c]) for _, _, c in names] for row in rows]).reshape(-1, 6, 4)
    command = np.array([[float(row[c + "_cmd"]) for _, _, c in names] for row in rows])
    t = np.array([float(row["t"]) for row in rows])
    suction = np.array([[float(row[f"leg{j}_suction"]) for j in range(1, 7)] for row in rows])
    # Written with 7 significant digits.
    assert np.allclose(measured, r.q, rtol=1e-6, atol=1e-9)
    assert np.allclose(command.reshape(-1, 6, 4), r.q_cmd, rtol=1e-6, atol=1e-9)
    assert np.allclose(t, np.arange(r.n) * TS, rtol=0.0, atol=1e-9)
    assert np.allclose(suction, r.suction, rtol=0.0, atol=1e-4)


def test_a_long_csv_has_every_row_once_in_order(tmp_path):
    """More rows than the writer's chunk: a made-up result, each row's values its index."""
    n = 4321
    k = np.arange(n, dtype=float)
    result = SimpleNamespace(
        n=n,
        t=k * TS,
        pose=np.repeat(k[:, None], 3, axis=1),
        pose_ref=np.repeat(k[:, None], 3, axis=1),
        u=np.repeat(k[:, None], 3, axis=1),
        period=np.arange(n),
        mpc_iters=np.arange(n),
        mpc_status=["solved"] * n,
        mpc_ms=k,
        q=np.repeat(k, 24).reshape(n, 6, 4) * 1e-4,
        q_cmd=-np.repeat(k, 24).reshape(n, 6, 4) * 1e-4,
        suction=np.ones((n, 6)),
    )
    path = tmp_path / "timeseries.csv"
    write_timeseries(result, path)
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == n
    assert [int(r["period"]) for r in rows] == list(range(n))
    assert np.allclose([float(r["leg6_q4"]) for r in rows], k * 1e-4, rtol=1e-6, atol=0.0)
    assert np.allclose([float(r["leg1_q1_cmd"]) for r in rows], -k * 1e-4, rtol=1e-6, atol=0.0)


# ---- every joint at its limits +- 0.01 rad -------------------------------------------
DELTA = 0.01
EDGE_CASES = [
    (k, side, outside) for k in range(4) for side in ("lower", "upper") for outside in (True, False)
]


def _at_edge(k: int, side: str, outside: bool, leg: int = 2):
    """Joints all 0 (inside every range) but joint k of ``leg`` 0.01 rad from a limit;
    the expected signed excess of the leg's joints."""
    q = np.zeros((6, 4))
    sign = 1.0 if side == "upper" else -1.0
    limit = HI[k] if side == "upper" else LO[k]
    q[leg, k] = limit + sign * (DELTA if outside else -DELTA)
    want = np.zeros((6, 4))
    if outside:
        want[leg, k] = sign * DELTA
    return q, limit, want


@pytest.mark.parametrize("k, side, outside", EDGE_CASES)
def test_every_joint_near_its_limits_is_flagged_by_monitor_and_plants(k, side, outside):
    q, limit, want = _at_edge(k, side, outside)
    # The monitor on one measured configuration.
    checks = Monitor(GEOM).check(q[None], np.ones(6), None)
    assert checks.violations == int(outside)
    assert checks.max_excess == pytest.approx(DELTA if outside else 0.0, abs=1e-12)
    # The kinematic plant: the joints are the targets, unclamped; a clamp is counted.
    kin = KinematicPlant(GEOM, TS)
    kin.reset(np.zeros(3))
    tick = kin.apply(0.0, Action(q=q, suction=np.ones(6), stride=(np.zeros(3), 0.0, 1.0)))
    assert np.array_equal(tick.q_steps[-1], q)
    assert tick.clamps == int(outside)


@pytest.fixture(scope="module")
def physics_plant():
    return PhysicsPlant(GEOM, TS, "floor", timestep=TIMESTEP)


@pytest.mark.parametrize("k, side, outside", EDGE_CASES)
def test_the_physics_plants_safety_layer_clamps_exactly_the_targets_out_of_range(
    k, side, outside, physics_plant
):
    q, limit, _ = _at_edge(k, side, outside)
    plant = physics_plant
    plant.reset(np.zeros(3), settle=0.0)
    tick = plant.apply(0.0, Action(q=q, suction=np.ones(6)))
    assert tick.clamps == int(outside)
    want = q.copy()
    if outside:
        want[2, k] = limit
    assert np.array_equal(tick.q_command, want)
    assert np.array_equal(tick.q_request, q)
