"""Sweeps: the table holds what each run really ran, determinism, failures, resume, Ray."""

from __future__ import annotations

import csv
import importlib.util
import itertools
import json
import shutil

import numpy as np
import pytest

from welch_sim.cli import main
from welch_sim.exceptions import ScenarioError
from welch_sim.sweep import load_sweep, run_sweep, sweep_from_dict

# Metrics that depend on the machine's load, not on the run.
WALL_CLOCK = {"wall_time_s", "real_time_factor", "mpc_ms_median", "mpc_ms_p99"}
POSE_LOW = [-0.1, -1.1, -0.2]
POSE_HIGH = [0.1, -0.9, 0.2]
DURATIONS = [1.0, 1.5]  # [s] short kinematic runs of the paper's reference

SWEEP_TOML = f"""
name = "small"
base = "paper_kinematic"
seed = 3
[set]
"run.settle_time" = 0.5
[grid]
"run.duration" = {DURATIONS}
[random]
n = 2
"initial.pose" = {{low = {POSE_LOW}, high = {POSE_HIGH}}}
"""


def read_table(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def read_timeseries(run_dir):
    with open(run_dir / "timeseries.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def pose_of(row):
    return [float(row[f"initial.pose[{i}]"]) for i in range(3)]


@pytest.fixture(scope="module")
def sweep_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("sweep") / "small.toml"
    path.write_text(SWEEP_TOML)
    return path


@pytest.fixture(scope="module")
def first(sweep_file, tmp_path_factory):
    """The small sweep run once with 2 local workers (shared by the tests below)."""
    out = tmp_path_factory.mktemp("first") / "out"
    res = run_sweep(load_sweep(sweep_file), out, workers=2)
    return out, res


def test_table_rows_hold_the_parameters_each_run_used(first):
    out, res = first
    rows = read_table(out / "sweep.csv")
    assert [r["run_id"] for r in rows] == ["r0000", "r0001", "r0002", "r0003"]
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows), rows
    # grid x samples: each duration with the same two sampled poses, first key slowest
    assert [float(r["run.duration"]) for r in rows] == [1.0, 1.0, 1.5, 1.5]
    poses = [pose_of(r) for r in rows]
    assert poses[0] == poses[2] and poses[1] == poses[3] and poses[0] != poses[1]
    for p in poses:
        assert np.all(np.asarray(p) >= POSE_LOW) and np.all(np.asarray(p) <= POSE_HIGH)
    for r in rows:
        ts = read_timeseries(out / r["run_id"])
        # what the run itself recorded: its start pose and its length (t_s = 0.01 s)
        first_pose = [float(ts[0][k]) for k in ("x", "y", "theta")]
        assert first_pose == pytest.approx(pose_of(r), abs=1e-8)
        assert len(ts) == round(float(r["run.duration"]) / 0.01)
        assert float(r["duration_s"]) == pytest.approx(float(r["run.duration"]))
        assert float(r["settle_time_s"]) == 0.5
        summary = json.loads((out / r["run_id"] / "summary.json").read_text())
        assert float(r["rms_position_error_m"]) == summary["rms_position_error_m"]
    assert res.plot_path is not None and res.plot_path.stat().st_size > 0
    plan = json.loads((out / "plan.json").read_text())
    assert plan["runs"]["r0003"]["initial.pose"] == poses[3]


def test_same_sweep_gives_identical_metrics(first, sweep_file, tmp_path):
    out, _ = first
    again = run_sweep(load_sweep(sweep_file), tmp_path / "again", workers=1)
    a, b = read_table(out / "sweep.csv"), read_table(again.csv_path)
    assert a[0].keys() == b[0].keys()
    compared = [k for k in a[0] if k not in WALL_CLOCK]
    assert "rms_position_error_m" in compared and "max_stretch_m" in compared
    for ra, rb in zip(a, b, strict=True):
        assert {k: ra[k] for k in compared} == {k: rb[k] for k in compared}


def test_failed_runs_are_recorded_and_do_not_stop_the_sweep(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(
        'base = "paper_kinematic"\n'
        '[set]\n"controller.n_p" = 2\n'
        '[grid]\n"controller.n_c" = [1, 3]\n"run.duration" = [1.0, 80.0]\n'
    )
    out = tmp_path / "out"
    code = main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"])
    assert code == 1
    assert "3 of 4 runs failed" in capsys.readouterr().err
    rows = {(r["controller.n_c"], r["run.duration"]): r for r in read_table(out / "sweep.csv")}
    assert rows[("1", "1.0")]["status"] == "ok"
    assert rows[("1", "1.0")]["rms_position_error_m"] != ""
    # n_c > n_p: rejected by the scenario validation inside the run
    for d in ("1.0", "80.0"):
        bad = rows[("3", d)]
        assert bad["status"] == "failed" and "controller.n_c" in bad["error"], bad
        assert "paper_kinematic.toml with the run's sweep keys: controller.n_c" in bad["error"]
        assert bad["rms_position_error_m"] == ""
    # 80 s is longer than the paper's reference: raised by the run loop itself
    long = rows[("1", "80.0")]
    assert long["status"] == "failed" and "run.duration" in long["error"], long
    assert sorted(p.name for p in out.iterdir() if p.name.startswith("r")) == ["r0000"]


def test_resume_skips_completed_runs(first, sweep_file, tmp_path):
    src, res0 = first
    out = tmp_path / "resumed"
    shutil.copytree(src, out)
    kept = out / "r0000" / "summary.json"
    stamp = kept.stat().st_mtime_ns
    shutil.rmtree(out / "r0002")
    res = run_sweep(load_sweep(sweep_file), out, workers=2)
    assert res.n_resumed == 3
    assert [r["resumed"] for r in res.rows] == [True, True, False, True]
    assert kept.stat().st_mtime_ns == stamp  # not re-run
    assert (out / "r0002" / "summary.json").is_file()  # re-run
    for r0, r1 in zip(res0.rows, res.rows, strict=True):
        assert r0["summary"]["rms_position_error_m"] == r1["summary"]["rms_position_error_m"]


def test_resume_refuses_an_out_of_another_sweep(first, sweep_file, tmp_path, capsys):
    src, _ = first
    out = tmp_path / "other"
    shutil.copytree(src, out)
    other = tmp_path / "other.toml"
    other.write_text(SWEEP_TOML.replace("seed = 3", "seed = 4"))
    assert main(["sweep", str(other), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "--out" in err and "--force" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ('base = "paper_kinematic"\n[grid]\n"controller.n_pp" = [1]\n', "controller.n_pp"),
        ('base = "paper_kinematic"\n[grid]\n"control.n_p" = [1]\n', "control.n_p"),
        ('base = "paper_kinematic"\n[grid]\n"controller.n_p" = [1.5]\n', "controller.n_p"),
        ('base = "paper_kinematic"\n[grid]\n"run.mode" = ["fast"]\n', "run.mode"),
        ('base = "paper_kinematic"\n[grid]\n"run.duration" = []\n', "grid.run.duration"),
        ('base = "paper_kinematic"\n[set]\n"run.duration" = -1.0\n', "run.duration"),
        ('base = "paper_kinematic"\n[random]\nn = 0\n"run.duration" = {low=1, high=2}\n', "n"),
        (
            'base = "paper_kinematic"\n[random]\nn = 2\n"run.duration" = {low=2.0, high=1.0}\n',
            "random.run.duration",
        ),
        (
            'base = "paper_kinematic"\n[random]\nn = 2\n"initial.pose" = {low=[0, 0], high=1}\n',
            "random.initial.pose.low",
        ),
        (
            'base = "paper_kinematic"\n[set]\n"run.seed" = 1\n[grid]\n"run.seed" = [1, 2]\n',
            "grid.run.seed",
        ),
        ('base = "no_such_scenario"\n', "base"),
        ('base = "paper_kinematic"\nseeds = 1\n', "seeds"),
    ],
)
def test_bad_sweep_files_exit_2_with_one_line(tmp_path, capsys, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError) as exc:
        load_sweep(path)
    msg = str(exc.value)
    assert msg.startswith(str(path)) and key in msg and "\n" not in msg
    assert main(["sweep", str(path), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("text", "keys"),
    [
        (
            'base = "realistic_floor"\n[grid]\n"physics.cup_model" = ["vacuum", "ideal"]\n',
            'run r0001 (grid.physics.cup_model = "ideal")',
        ),
        (
            'base = "realistic_wall"\n[set]\n"physics.cup_model" = "ideal"\n'
            '[random]\nn = 1\n"physics.odometry_fit" = {choices = ["vacuum"]}\n',
            'run r0000 (set.physics.cup_model = "ideal", random.physics.odometry_fit = "vacuum")',
        ),
    ],
)
def test_a_sweep_run_with_the_vacuum_fit_and_ideal_cups_is_refused_up_front(
    tmp_path, capsys, text, keys
):
    # Each expanded run is checked as its start would check it (welch_sim.runner
    # check_odometry_fit), before the sweep writes anything: exit 2, one line naming the
    # sweep file, the run and its keys, the key refused and the value allowed.
    path = tmp_path / "fit.toml"
    path.write_text(text)
    out = tmp_path / "o"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert f"{path}: {keys}: physics.odometry_fit: " in err
    assert 'the run\'s is "ideal" (physics.cup_model); allowed with it: "equal"' in err
    assert not out.exists()
    # With the equal-weight fit the same cups are fine.
    path.write_text(
        'base = "realistic_floor"\n[set]\n"physics.odometry_fit" = "equal"\n'
        '[grid]\n"physics.cup_model" = ["vacuum", "ideal"]\n'
    )
    assert len(load_sweep(path).runs) == 2


def test_random_samples_follow_their_distributions(tmp_path):
    data = {
        "base": "paper_kinematic",
        "seed": 7,
        "random": {
            "n": 200,
            "controller.n_p": {"low": 10, "high": 12},
            "controller.q_weight": {"low": 1.0, "high": 100.0, "log": True},
            "controller.limb_model": {"choices": ["period_state", "semi_period"]},
        },
    }
    sw = sweep_from_dict(data, source="mem.toml")
    n_p = [r.params["controller.n_p"] for r in sw.runs]
    assert set(n_p) == {10, 11, 12} and all(type(v) is int for v in n_p)
    q = np.asarray([r.params["controller.q_weight"] for r in sw.runs])
    assert q.shape == (200, 3) and q.min() >= 1.0 and q.max() <= 100.0
    # log-uniform: about half of the samples below the geometric mean 10
    assert 0.35 < np.mean(q < 10.0) < 0.65
    assert {r.params["controller.limb_model"] for r in sw.runs} == {"period_state", "semi_period"}
    again = sweep_from_dict(data, source="mem.toml")
    assert [r.params for r in again.runs] == [r.params for r in sw.runs]
    # the grid alone: the Cartesian product in file order
    grid = {"controller.n_p": [10, 30], "controller.n_c": [1, 2, 5]}
    sw = sweep_from_dict({"base": "paper_kinematic", "grid": grid}, source="mem.toml")
    expected = [
        {"controller.n_p": a, "controller.n_c": b} for a, b in itertools.product(*grid.values())
    ]
    assert [r.params for r in sw.runs] == expected


def test_shipped_sweeps_load():
    from welch_sim.sweep import SWEEP_DIR

    files = sorted(SWEEP_DIR.glob("*.toml"))
    assert files
    for f in files:
        assert len(load_sweep(f).runs) >= 2


@pytest.mark.skipif(
    importlib.util.find_spec("ray") is not None, reason="ray is installed: nothing to report"
)
def test_ray_backend_without_ray_names_the_extra(sweep_file, tmp_path, capsys):
    code = main(["sweep", str(sweep_file), "--backend", "ray", "--out", str(tmp_path / "o")])
    assert code == 2
    assert "pip install -e '.[ray]'" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


@pytest.mark.skipif(
    importlib.util.find_spec("ray") is None,
    reason="ray is not installed (optional extra: pip install -e '.[ray]')",
)
def test_ray_backend_gives_the_local_table(first, sweep_file, tmp_path):
    out, _ = first
    res = run_sweep(load_sweep(sweep_file), tmp_path / "ray", workers=2, backend="ray")
    a, b = read_table(out / "sweep.csv"), read_table(res.csv_path)
    compared = [k for k in a[0] if k not in WALL_CLOCK]
    assert [{k: r[k] for k in compared} for r in a] == [{k: r[k] for k in compared} for r in b]
    assert (tmp_path / "ray" / "r0003" / "timeseries.csv").is_file()


def test_unknown_metric_exits_2_and_keeps_the_runs(first, sweep_file, tmp_path, capsys):
    src, _ = first
    out = tmp_path / "metric"
    shutil.copytree(src, out)
    args = ["sweep", str(sweep_file), "--out", str(out), "--quiet"]
    assert main([*args, "--metric", "rms_position_eror_m"]) == 2
    err = capsys.readouterr().err
    assert "--metric" in err and "rms_position_error_m" in err and err.count("\n") == 1
    assert (out / "r0003" / "summary.json").is_file()
    assert main([*args, "--metric", "max_stretch_m"]) == 0
    assert (out / "sweep_max_stretch_m.png").stat().st_size > 0


def test_a_sweep_never_replaces_what_it_did_not_write(tmp_path, capsys):
    sweep = tmp_path / "s.toml"
    sweep.write_text('base = "paper_kinematic"\n[set]\n"run.duration" = 0.3\n')
    # --force into a directory of other files, one of them named like a run.
    out = tmp_path / "mine"
    (out / "r0000").mkdir(parents=True)
    (out / "r0000" / "data.csv").write_text("keep")
    assert main(["sweep", str(sweep), "--out", str(out), "--force", "--quiet"]) == 2
    assert "r0000" in capsys.readouterr().err
    assert (out / "r0000" / "data.csv").read_text() == "keep"
    assert sorted(p.name for p in out.rglob("*")) == ["data.csv", "r0000"]
    # A sweep's own output with a file added into a run's directory: refused, kept.
    done = tmp_path / "done"
    assert main(["sweep", str(sweep), "--out", str(done), "--quiet"]) == 0
    (done / "r0000" / "notes.txt").write_text("keep")
    (done / "r0000" / "summary.json").unlink()  # so that the run would be run again
    assert main(["sweep", str(sweep), "--out", str(done), "--quiet"]) == 2
    assert "notes.txt" in capsys.readouterr().err
    assert (done / "r0000" / "notes.txt").read_text() == "keep"


def test_a_reference_key_its_type_does_not_take_is_refused_up_front(tmp_path, capsys):
    """The reference table is free-form in a sweep: a key its type does not take is
    refused with the sweep file and the run before any run starts (exit 2, one line,
    nothing written), as the same key in a scenario is."""
    path = tmp_path / "typo.toml"
    path.write_text(
        'name = "typo"\nbase = "paper_kinematic"\n[set]\n"run.duration" = 1.0\n'
        '[grid]\n"reference.speeed" = [0.1, 0.2]\n'
    )
    out = tmp_path / "o"
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert f"{path}: run r0000 (" in err and "grid.reference.speeed = 0.1" in err, err
    assert "reference.speeed: unknown key for type 'paper'" in err, err
    assert not out.exists()


def test_a_metric_null_in_every_finished_run_is_named_null(first, sweep_file, tmp_path, capsys):
    """A summary key that no finished run has as a number (e.g. a time to converge that
    no short run reaches) is not "unknown": the error says it is null."""
    src, res = first
    summaries = [json.loads((src / r["run_id"] / "summary.json").read_text()) for r in res.rows]
    null = [k for k in summaries[0] if all(s.get(k) is None for s in summaries)]
    assert null, "every summary key has a value in some run"
    out = tmp_path / "null"
    shutil.copytree(src, out)
    args = ["sweep", str(sweep_file), "--out", str(out), "--quiet", "--metric", null[0]]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert f"metric {null[0]!r} is null in every finished run ({len(summaries)})" in err, err
    assert "unknown" not in err and err.count("\n") == 1


def test_an_unknown_sweep_name_lists_the_shipped_ones(capsys):
    from welch_sim.sweep import SWEEP_DIR

    assert main(["sweep", "paper_kinematic_horizn", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "sweep file not found (did you mean 'paper_kinematic_horizon'?)" in err, err
    assert "(welch-sim list --sweeps)" in err
    for f in SWEEP_DIR.glob("*.toml"):
        assert f.stem in err
    # welch-sim list --sweeps: one line per shipped sweep, its name and description
    assert main(["list", "--sweeps"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split()[0] for line in lines] == sorted(f.stem for f in SWEEP_DIR.glob("*.toml"))
    for line in lines:
        assert load_sweep(line.split()[0]).description in line


def test_an_address_without_the_ray_backend_is_bad_input(sweep_file, tmp_path, capsys):
    out = tmp_path / "o"
    argv = ["sweep", str(sweep_file), "--out", str(out), "--address", "1.2.3.4:6379"]
    assert main([*argv, "--quiet"]) == 2
    assert "--address: needs --backend ray" in capsys.readouterr().err
    assert not out.exists()


def test_read_table_gives_the_runs_values_back_typed(first):
    """``read_table``: every metric a run's summary.json holds as a number comes back as
    that number exactly, a null as None, the parameters as plan.json has them, the
    status as its string and ``resumed`` as 0."""
    from welch_sim.sweep import read_table

    out, res = first
    plan = json.loads((out / "plan.json").read_text())
    params = plan["runs"]
    rows = read_table(out / "sweep.csv")
    assert [r["run_id"] for r in rows] == [r["run_id"] for r in res.rows]
    for row in rows:
        summary = json.loads((out / row["run_id"] / "summary.json").read_text())
        for k, v in summary.items():
            if k in row and (v is None or isinstance(v, (int, float))):
                assert row[k] == v and type(row[k]) is type(v), (k, row[k], v)
        assert row["run.duration"] == params[row["run_id"]]["run.duration"]
        pose = params[row["run_id"]]["initial.pose"]
        assert [row[f"initial.pose[{i}]"] for i in range(3)] == pose
        assert row["status"] == "ok" and row["resumed"] == 0


def test_a_second_sweep_into_a_directory_being_written_is_refused(sweep_file, tmp_path, capsys):
    """While one sweep writes into a directory (its lock held, here by this process), a
    second one into it is bad input (exit 2, one line) and writes nothing there; once
    the lock is released the same sweep runs."""
    import fcntl
    import os

    out = tmp_path / "busy"
    out.mkdir()
    fd = os.open(out, os.O_RDONLY)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    try:
        argv = ["sweep", str(sweep_file), "--out", str(out), "--quiet"]
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert f"{out}: --out: another sweep is writing into it" in err and err.count("\n") == 1
        assert list(out.iterdir()) == []
    finally:
        os.close(fd)
    assert main(["sweep", str(sweep_file), "--out", str(out), "--quiet", "--workers", "2"]) == 0
    assert (out / "sweep.csv").is_file()


def test_summary_only_keeps_each_runs_summary_and_resumes(sweep_file, first, tmp_path):
    """``--summary-only``: every run's directory holds its summary.json and periods.csv
    but no timeseries.csv or loads.csv; the table is the full sweep's (its metrics come
    from the summaries), and running the sweep again resumes every run."""
    src, _ = first
    out = tmp_path / "lean"
    argv = ["sweep", str(sweep_file), "--out", str(out), "--quiet", "--workers", "2"]
    assert main([*argv, "--summary-only"]) == 0
    run_dirs = sorted(p for p in out.iterdir() if p.is_dir())
    assert len(run_dirs) == 4
    for d in run_dirs:
        names = {p.name for p in d.iterdir()}
        assert {"summary.json", "periods.csv"} <= names, names
        assert not names & {"timeseries.csv", "loads.csv"}, names
        assert (src / d.name / "timeseries.csv").is_file()  # the full sweep keeps them
    lean, full = read_table(out / "sweep.csv"), read_table(src / "sweep.csv")
    compared = [k for k in full[0] if k not in WALL_CLOCK]
    assert [{k: r[k] for k in compared} for r in lean] == [
        {k: r[k] for k in compared} for r in full
    ]
    res = run_sweep(load_sweep(sweep_file), out, workers=2, summary_only=True)
    assert res.n_resumed == 4
