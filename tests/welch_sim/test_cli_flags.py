"""Command-line flags over a scenario file: what a flag that replaces the reference does
to the run's length, and errors about a flag's value naming the flag."""

from __future__ import annotations

import json

import pytest

from welch_sim.cli import main


def _csv(path, seconds: float, dt: float = 0.5):
    """A straight reference from the shipped scenarios' start pose (0, -1), ``seconds``
    long, at 2 cm/s."""
    n = round(seconds / dt)
    rows = [f"{k * dt:g},{0.02 * k * dt:g},-1" for k in range(n + 1)]
    path.write_text("t,x,y\n" + "\n".join(rows) + "\n")
    return path


def _run(argv, capsys):
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.err.strip()


def test_a_csv_shorter_than_the_files_duration_runs_to_its_end(tmp_path, capsys):
    # paper_kinematic sets run.duration = 50 s; the CSV lasts 2 s.
    ref = _csv(tmp_path / "ref.csv", 2.0)
    out = tmp_path / "out"
    argv = ["run", "paper_kinematic", "--reference-csv", str(ref), "--out", str(out)]
    code, err = _run([*argv, "--no-plots", "--quiet"], capsys)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["duration_s"] == pytest.approx(2.0)


def test_a_csv_longer_than_the_files_duration_keeps_the_files_duration(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text('[run]\nmode = "kinematic"\nduration = 1.0\n')
    ref = _csv(tmp_path / "ref.csv", 3.0)
    out = tmp_path / "out"
    argv = ["run", str(scen), "--reference-csv", str(ref), "--out", str(out)]
    code, err = _run([*argv, "--no-plots", "--quiet"], capsys)
    assert code == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["duration_s"] == pytest.approx(1.0)


def test_a_duration_flag_beyond_the_csv_is_blamed_on_the_flag(tmp_path, capsys):
    ref = _csv(tmp_path / "ref.csv", 2.0)
    argv = ["run", "paper_kinematic", "--reference-csv", str(ref), "--duration", "5"]
    code, err = _run([*argv, "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert code == 2
    assert err == "welch-sim: --duration: must be <= the reference's length 2.000 s, got 5.0"
    assert not (tmp_path / "out").exists()


def test_a_duration_in_the_file_beyond_its_reference_is_blamed_on_the_file(tmp_path, capsys):
    ref = _csv(tmp_path / "ref.csv", 2.0)
    scen = tmp_path / "s.toml"
    scen.write_text(
        f'[run]\nmode = "kinematic"\nduration = 5.0\n[reference]\ntype = "csv"\npath = "{ref}"\n'
    )
    code, err = _run(["run", str(scen), "--out", str(tmp_path / "out"), "--quiet"], capsys)
    assert code == 2
    assert err == (
        f"welch-sim: {scen}: run.duration: must be <= the reference's length 2.000 s, got 5.0"
    )


@pytest.mark.parametrize(
    "flags, start",
    [
        (["--scene", "incline:200"], "welch-sim: --scene: must be one of floor, wall"),
        (["--policy", "const"], "welch-sim: --policy: must be \"module:factory\", got 'const'"),
    ],
)
def test_a_bad_flag_value_names_the_flag_not_the_file(tmp_path, capsys, flags, start):
    code, err = _run(["run", "paper_kinematic", *flags, "--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert err.startswith(start), err
    assert "paper_kinematic.toml" not in err and "\n" not in err


def test_a_joint_level_policy_in_a_kinematic_run_blames_the_flags_that_set_them(tmp_path, capsys):
    """``paper`` sets neither controller.level nor a policy: with ``--level joint`` and
    ``--mode kinematic`` the error names both flags, not keys of the file; a file that
    sets the level is blamed for it, with the flag that made the run kinematic."""
    from pathlib import Path

    policy = Path(__file__).resolve().parents[2] / "examples" / "joint_policy.py"
    out = tmp_path / "out"
    flags = ["--mode", "kinematic", "--out", str(out), "--quiet"]
    argv = ["run", "paper", "--level", "joint", "--policy", f"{policy}:make", *flags]
    code, err = _run(argv, capsys)
    assert code == 2 and len(err.splitlines()) == 1, err
    assert err.startswith("welch-sim: --level: a joint-level policy needs run.mode"), err
    assert "(--mode;" in err and "paper.toml" not in err, err
    code, err = _run(["run", "floor_to_wall", *flags], capsys)
    assert code == 2 and "floor_to_wall.toml: controller.level:" in err, err
    assert "(--mode;" in err, err
    assert not out.exists()
