"""The CLI as a shell uses it: stdout piped into a reader that stops early."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from welch_sim.cli import main

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("args", [["list"], ["info", "--gait", "wave"]])
def test_a_reader_that_closes_stdout_early_gets_no_traceback(args):
    # The reader end is closed before the program writes a byte (its imports take far
    # longer than this), so its first write to stdout meets a closed pipe, as under
    # ``| head -2`` once head has its lines.
    read_end, write_end = os.pipe()
    proc = subprocess.Popen(
        [sys.executable, "-m", "welch_sim.cli", *args],
        cwd=REPO,
        stdout=write_end,
        stderr=subprocess.PIPE,
        text=True,
    )
    os.close(write_end)
    os.close(read_end)
    _, err = proc.communicate(timeout=120)
    assert err == "", err
    assert proc.returncode == 128 + signal.SIGPIPE  # what a shell reports for SIGPIPE


def test_a_broken_pipe_that_is_not_stdouts_is_an_error(monkeypatch):
    """Only stdout's reader gone is the quiet exit 141: a BrokenPipeError from anything
    else (a worker's pipe, a socket) while stdout is fine propagates."""
    import welch_sim.cli as cli

    def broken(argv):
        raise BrokenPipeError("a worker's pipe")

    monkeypatch.setattr(cli, "_main", broken)
    read_end, write_end = os.pipe()  # stdout a pipe whose reader is still there
    try:
        with open(write_end, "w", closefd=False) as out:
            monkeypatch.setattr(sys, "stdout", out)
            assert not cli._stdout_reader_gone()
            with pytest.raises(BrokenPipeError, match="a worker's pipe"):
                cli.main([])
        os.close(read_end)  # now the reader is gone: the same error is the quiet exit
        read_end = None
        with open(write_end, "w", closefd=False) as out:
            monkeypatch.setattr(sys, "stdout", out)
            assert cli._stdout_reader_gone()
    finally:
        os.close(write_end)
        if read_end is not None:
            os.close(read_end)


_OSMESA_PROBE = """
import mujoco
try:
    mujoco.Renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 48, 64).close()
    print("ok")
except Exception as exc:
    print(type(exc).__name__ + ": " + str(exc).split(" Check bool(")[0])
"""


def _osmesa_failure() -> str:
    """Why MuJoCo's own renderer does not start with MUJOCO_GL=osmesa ("ok" if it does),
    asked of MuJoCo directly in a fresh process."""
    env = {**os.environ, "MUJOCO_GL": "osmesa"}
    out = subprocess.run(
        [sys.executable, "-c", _OSMESA_PROBE], env=env, capture_output=True, text=True
    )
    return out.stdout.strip().splitlines()[-1]


@pytest.mark.parametrize("workers", [0, 2])
def test_a_renderer_that_cannot_start_is_one_line_with_its_reason(tmp_path, workers):
    reason = _osmesa_failure()
    if reason == "ok":
        pytest.skip("OSMesa is installed here: MUJOCO_GL=osmesa renders")
    scen = tmp_path / "s.toml"
    scen.write_text(
        '[run]\nmode = "physics"\nduration = 0.1\nvideo = true\n[physics]\nsettle = 0.0\n'
        f"[video]\nworkers = {workers}\n"
    )
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "welch_sim.cli", "run", str(scen), "--out", str(out)]
        + ["--no-plots", "--quiet"],
        cwd=REPO,
        env={**os.environ, "MUJOCO_GL": "osmesa"},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr  # the run goes on without video (README)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("welch-sim: no video:"), proc.stderr
    assert reason in lines[0]
    assert "set MUJOCO_GL=osmesa" not in lines[0]  # the setting in force is no advice
    summary = json.loads((out / "summary.json").read_text())
    assert reason in summary["video_error"], summary["video_error"]
    assert not (out / "video.mp4").exists()


@pytest.mark.parametrize(
    "scenario, flags",
    [
        ("paper_kinematic", ["--video"]),
        ("paper", ["--mode", "kinematic"]),  # paper.toml sets [run] video = true
    ],
)
def test_a_kinematic_run_asked_for_a_video_says_it_has_none(tmp_path, capsys, scenario, flags):
    out = tmp_path / "out"
    argv = ["run", scenario, *flags, "--duration", "0.5", "--out", str(out), "--no-plots"]
    assert main([*argv, "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no video in kinematic mode" in err[0], err
    summary = json.loads((out / "summary.json").read_text())
    assert "kinematic" in summary["video_error"]
    assert not (out / "video.mp4").exists()


def test_a_kinematic_run_without_a_video_says_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    argv = ["run", "paper_kinematic", "--duration", "0.5", "--out", str(out), "--no-plots"]
    assert main([*argv, "--quiet"]) == 0
    assert capsys.readouterr().err == ""
    assert "video_error" not in json.loads((out / "summary.json").read_text())


def _rms_from_rows(path, t_from: float) -> float:
    import csv

    with open(path) as fh:
        rows = [r for r in csv.DictReader(fh) if float(r["t"]) >= t_from - 1e-9]
    err = [
        math.hypot(float(r["x"]) - float(r["x_ref"]), float(r["y"]) - float(r["y_ref"]))
        for r in rows
    ]
    return math.sqrt(sum(e * e for e in err) / len(err))


@pytest.mark.parametrize(
    "settle, window, note",
    [
        (15.0, 0.0, " (the whole run: shorter than settle_time 15 s)"),  # the default
        (1.0, 1.0, ""),
    ],
)
def test_the_rms_window_is_the_settle_time_or_the_whole_of_a_shorter_run(
    tmp_path, capsys, settle, window, note
):
    scen = tmp_path / "s.toml"
    scen.write_text(f'[run]\nmode = "kinematic"\nduration = 2.0\nsettle_time = {settle}\n')
    out = tmp_path / "out"
    assert main(["run", str(scen), "--out", str(out), "--no-plots"]) == 0
    line = capsys.readouterr().out.splitlines()[0]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rms_window_start_s"] == window
    rms = _rms_from_rows(out / "timeseries.csv", window)
    assert summary["rms_position_error_m"] == pytest.approx(rms, rel=1e-6)
    assert f"RMS position error after {window:g} s{note}: {rms * 100:.2f} cm" in line, line
