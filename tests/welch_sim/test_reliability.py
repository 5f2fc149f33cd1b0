"""Reliability: solver faults inside a full run, diverged physics, Ctrl-C, determinism,
bad input, physical disturbances, and the limits claim on random references."""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from controllers.geometry import RobotGeometry
from welch_sim.app import run_scenario
from welch_sim.cli import main
from welch_sim.metrics import summarize
from welch_sim.runner import (
    default_plant_factory,
    make_controller,
    make_geometry,
    run_loop,
)
from welch_sim.scenario import load_scenario, scenario_from_dict, with_overrides

GEOM = RobotGeometry.from_params()
REPO = Path(__file__).resolve().parents[2]


def _in_range(q, tol=1e-3):
    return bool(np.all(q >= GEOM.q_lower - tol) and np.all(q <= GEOM.q_upper + tol))


# ---- solver faults ---------------------------------------------------------------


def test_injected_solver_faults_fall_back_and_the_run_continues(inject_solver_faults):
    # The solver on every step (no hot start), so that the faults land in the first
    # seconds (a step's later SQP iterations may call it too).
    s = with_overrides(
        load_scenario("paper_kinematic"),
        run={"duration": 3.0},
        controller={"qp_hot_start": False},
    )
    geom, _ = make_geometry(s)
    controller = make_controller(s, geom)
    mpc = controller.policy.mpc  # the paper's MPC behind the interface
    faults = {20: "infeasible", 60: "max_iter", 100: "nan", 140: "exception"}
    inject_solver_faults(mpc, faults)
    r = run_loop(s, controller=controller)
    assert r.n == 300
    statuses = [st_ for st_ in r.mpc_status if st_.startswith("fallback")]
    for expected in (
        "fallback_infeasible",
        "fallback_max_iter",
        "fallback_nonfinite",
        "fallback_exception",
    ):
        assert expected in statuses
    assert summarize(r)["mpc_fallbacks"] == int(np.sum(r.mpc_fallback)) >= len(faults)
    assert summarize(r)["mpc_qp_recoveries"] == 0  # a non-finite last iterate: no recovery
    assert np.all(np.isfinite(r.u)) and np.all(np.isfinite(r.q_cmd))
    assert _in_range(r.q)


def test_solves_stopped_at_the_iteration_limit_are_recovered_exactly(inject_solver_faults):
    """OSQP stopped at its iteration limit with its iterate as it is: the MPC solves each
    such QP exactly from that iterate's active set, so the run has no fallback and its
    strides are those of the run without the faults, to the bit."""
    s = with_overrides(
        load_scenario("paper_kinematic"),
        run={"duration": 3.0},
        controller={"qp_hot_start": False},
    )
    geom, _ = make_geometry(s)
    clean = run_loop(s, controller=make_controller(s, geom))
    controller = make_controller(s, geom)
    mpc = controller.policy.mpc
    faults = dict.fromkeys((5, 20, 60, 100, 140, 250), "max_iter_recoverable")
    solver = inject_solver_faults(mpc, faults)
    r = run_loop(s, controller=controller)
    assert solver.calls >= max(faults)  # every fault was injected
    assert not np.any(r.mpc_fallback) and set(r.mpc_status) == {"solved"}
    assert mpc.qp_recoveries == len(faults)
    assert np.array_equal(r.u, clean.u)
    # summary.json counts them (and none in the run without the faults)
    assert summarize(r)["mpc_qp_recoveries"] == len(faults)
    assert summarize(clean)["mpc_qp_recoveries"] == 0


# ---- diverged physics --------------------------------------------------------------
def test_non_finite_simulator_pose_stops_the_run_cleanly(tmp_path):
    s = with_overrides(load_scenario("paper"), run={"duration": 3.0, "video": False})

    def factory(sc, geom, params):
        plant = default_plant_factory(sc, geom, params)
        real_pose = plant.pose

        def pose():
            if plant.data.time >= 1.0:
                plant.data.qpos[plant.root_q] = np.nan  # what a diverged integrator leaves
            return real_pose()

        plant.pose = pose
        return plant

    r = run_loop(s, plant_factory=factory)
    m = summarize(r)
    assert m["diverged"] and m["fell"]
    assert 90 <= r.n <= 110  # stopped at about 1 s with the rows so far
    assert np.all(np.isfinite(r.pose))


def test_unstable_physics_stops_the_run_instead_of_restarting_from_home(tmp_path, monkeypatch):
    """A velocity MuJoCo rejects (it then resets the state to the model's default and
    carries on) is reported as a divergence, not walked on from the home pose."""
    monkeypatch.chdir(tmp_path)  # MuJoCo logs its warning to MUJOCO_LOG.TXT here
    s = with_overrides(load_scenario("paper"), run={"duration": 3.0, "video": False})

    def factory(sc, geom, params):
        plant = default_plant_factory(sc, geom, params)

        def kick(p, t):
            if abs(t - 1.0) < 1e-9:
                p.data.qvel[0] = 1e12  # what an exploding integrator produces

        plant.disturbance_hooks.append(kick)
        return plant

    r = run_loop(s, plant_factory=factory)
    assert r.diverged and r.fell
    assert 95 <= r.n <= 105  # stopped in the tick of the kick, rows so far kept
    assert any("diverged" in text for _, text in r.events)
    assert np.all(np.isfinite(r.pose))


# ---- Ctrl-C --------------------------------------------------------------------------
def test_sigint_writes_partial_outputs_and_exits_130(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    # The paper's run with a 0.5 ms physics step (20 per tick): long enough (~20 s)
    # that the interrupt below lands inside the control loop on any machine.
    scenario = tmp_path / "slow_paper.toml"
    scenario.write_text(
        'name = "slow_paper"\n[run]\nmode = "physics"\nduration = 50.0\n'
        '[reference]\ntype = "paper"\n[initial]\npose = [0.0, -1.0, 0.0]\n'
        "[physics]\ntimestep = 0.0005\n"
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "welch_sim.cli",
            "run",
            str(scenario),
            "--no-video",
            "--no-plots",
            "--quiet",
            "--out",
            str(out),
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        # A foreground run as a user starts it: Ctrl-C delivered (a test runner started
        # in the background has SIGINT ignored, which its children would inherit).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    # Interrupt once the run is under way: its temporary output directory exists.
    deadline = time.monotonic() + 120.0
    while not list(out.glob(".welch-sim-tmp-*")) and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err.decode()
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True
    with open(out / "timeseries.csv") as fh:
        rows = sum(1 for _ in fh) - 1
    assert 0 < rows < 5000


# ---- determinism -------------------------------------------------------------------
def _csv_without_wall_clock(path):
    with open(path) as fh:
        rows = list(csv.reader(fh))
    k = rows[0].index("mpc_ms")
    return [r[:k] + r[k + 1 :] for r in rows]


@pytest.mark.parametrize("name, duration", [("paper_kinematic", 3.0), ("paper", 1.5)])
def test_same_scenario_and_seed_twice_is_byte_identical(tmp_path, name, duration):
    s = with_overrides(
        load_scenario(name),
        run={"duration": duration, "video": False, "seed": 7},
        disturbance={"pose_noise": {}},
    )
    run_scenario(s, tmp_path / "a", plots=False)
    run_scenario(s, tmp_path / "b", plots=False)
    a = _csv_without_wall_clock(tmp_path / "a" / "timeseries.csv")
    b = _csv_without_wall_clock(tmp_path / "b" / "timeseries.csv")
    assert a == b
    assert (tmp_path / "a" / "periods.csv").read_bytes() == (
        tmp_path / "b" / "periods.csv"
    ).read_bytes()


# ---- bad input ---------------------------------------------------------------------
def _cli_error(args, capsys):
    code = main(args)
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "\n" not in err
    return err


def test_bad_reference_and_parameter_files_exit_2_and_write_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    csv_bad = tmp_path / "ref.csv"
    csv_bad.write_text("t,x,y\n0,0,0\n1,0.1,nan\n")
    err = _cli_error(
        ["run", "paper_kinematic", "--reference-csv", str(csv_bad), "--out", str(out)], capsys
    )
    assert "ref.csv" in err and "row" in err
    missing = tmp_path / "missing.csv"
    err = _cli_error(
        ["run", "paper_kinematic", "--reference-csv", str(missing), "--out", str(out)], capsys
    )
    assert "missing.csv" in err
    # A reference shorter than the run.
    short = tmp_path / "short.csv"
    short.write_text("t,x,y\n0,0,-1\n2,0.2,-1\n")
    err = _cli_error(
        [
            "run",
            "paper_kinematic",
            "--reference-csv",
            str(short),
            "--duration",
            "5",
            "--out",
            str(out),
        ],
        capsys,
    )
    assert err.startswith("welch-sim: --duration: must be <= the reference's length 2.000 s")
    # A robot parameter file with a negative length.
    params = (REPO / "models/welch/params.toml").read_text().replace("l2 = 0.15", "l2 = -0.15")
    pfile = tmp_path / "params.toml"
    pfile.write_text(params)
    scen = tmp_path / "s.toml"
    scen.write_text(
        f'[run]\nmode = "kinematic"\nduration = 1.0\n[physics]\nparams = "{pfile}"\n'
        '[reference]\ntype = "paper"\n'
    )
    err = _cli_error(["run", str(scen), "--out", str(out)], capsys)
    assert "geometry.l2" in err and "> 0" in err
    # An output directory that cannot be created.
    blocker = tmp_path / "file"
    blocker.write_text("x")
    err = _cli_error(
        ["run", "paper_kinematic", "--duration", "0.5", "--out", str(blocker / "sub")], capsys
    )
    assert "--out" in err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        ["ref.csv", "short.csv", "params.toml", "s.toml", "file"]
    )


def test_bad_disturbance_table_is_one_line():
    from welch_sim.exceptions import ScenarioError

    with pytest.raises(ScenarioError, match="disturbance.cup_failure.leg"):
        scenario_from_dict({"disturbance": {"cup_failure": {"leg": 7}}})
    with pytest.raises(ScenarioError, match="disturbance.pushh"):
        scenario_from_dict({"disturbance": {"pushh": {"t": 1.0}}})


# ---- physical disturbances ------------------------------------------------------------
ON_REFERENCE = (0.0, 1.5, 0.0)  # Eq. 21 at t = 0


@pytest.fixture(scope="module")
def floor_baseline():
    s = with_overrides(
        load_scenario("paper"),
        run={"duration": 8.0, "video": False, "settle_time": 0.0},
        initial={"pose": ON_REFERENCE},
    )
    return run_loop(s)


@pytest.mark.parametrize(
    "table",
    [
        {"push": {"t": 3.0, "impulse": [0.0, 5.0]}},
        {"cup_failure": {"t": 2.0, "leg": 1}},
        {"slip_patch": {"center": [0.5, 1.4], "size": [0.6, 0.6], "friction": 0.1}},
        {"pose_noise": {}},
    ],
    ids=["push", "cup_failure", "slip_patch", "pose_noise"],
)
def test_disturbance_on_the_floor_is_survived_and_recovered(table, floor_baseline):
    s = with_overrides(
        load_scenario("paper"),
        run={"duration": 8.0, "video": False, "settle_time": 0.0},
        initial={"pose": ON_REFERENCE},
        disturbance=table,
    )
    r = run_loop(s)
    # The disturbance really acted: the run differs from the undisturbed one.
    base = floor_baseline
    kind = next(iter(table))
    if kind == "pose_noise":
        assert np.max(np.abs(r.u - base.u)) > 1e-3  # the controller saw the noise
    else:
        k = int(round(table[kind].get("t", 0.0) / 0.01))  # the patch acts from t = 0
        assert np.array_equal(r.pose[:k], base.pose[:k])  # identical before it acts
        assert np.max(np.abs(r.q[k:] - base.q[k:])) > 1e-3  # and not after
    m = summarize(r)
    assert not m["fell"]
    assert m["joint_limit_violations"] == 0
    assert _in_range(r.q)
    (report,) = m["disturbances"]
    assert report["kind"] == kind
    if kind != "pose_noise":
        assert report["t_applied_s"] is not None  # it really acted
        assert report["recovery_time_s"] is not None and report["recovery_time_s"] <= 2.0
    assert m["max_position_error_m"] < 0.05


# ---- the limits claim on random references ------------------------------------------
waypoints = st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), min_size=2, max_size=4)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    waypoints,
    st.floats(0.05, 0.25),
    st.booleans(),
    st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
)
def test_random_references_keep_every_joint_in_range(wps, speed, directed, start):
    pts = np.array(wps)
    assume(np.min(np.linalg.norm(np.diff(pts, axis=0), axis=1)) >= 0.2)  # not degenerate
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    duration = min(8.0, length / speed)
    s = scenario_from_dict(
        {
            "run": {"mode": "kinematic", "duration": round(duration - 0.01, 2)},
            "reference": {
                "type": "polyline",
                "waypoints": [list(p) for p in wps],
                "speed": speed,
                "directed": directed,
            },
            "initial": {"pose": [pts[0, 0] + start[0], pts[0, 1] + start[1], start[2]]},
        }
    )
    r = run_loop(s)
    m = summarize(r)
    assert r.n >= 50
    assert m["joint_limit_violations"] == 0 and m["command_clamps"] == 0
    assert _in_range(r.q, tol=0.0)


@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    st.floats(-1.0, 1.0),
    st.floats(-1.0, 1.0),
    st.floats(-0.8, 0.8),
    st.floats(0.05, 0.2),
    st.floats(-math.pi, math.pi),
)
def test_random_physics_runs_keep_measured_joints_in_range(dx, dy, dth, speed, heading):
    """A few random physics runs: a line reference, a start pose within ~1 m of it."""
    s = scenario_from_dict(
        {
            "run": {"mode": "physics", "duration": 4.0, "settle_time": 0.0},
            "reference": {
                "type": "line",
                "start": [0.0, 0.0],
                "velocity": [speed * math.cos(heading), speed * math.sin(heading)],
                "duration": 4.0,
            },
            "initial": {"pose": [dx, dy, heading + dth]},
        }
    )
    r = run_loop(s)
    m = summarize(r)
    assert not m["fell"]
    assert m["joint_limit_violations"] == 0  # measured qpos at every physics step
    assert _in_range(r.q)
