"""What a run writes: CSV header, summary keys, plots, video, CLI exit codes."""

from __future__ import annotations

import csv
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from welch_sim.app import run_scenario
from welch_sim.cli import main
from welch_sim.exceptions import ScenarioError
from welch_sim.scenario import load_scenario, with_overrides

HEADER_START = [
    "t",
    "x",
    "y",
    "theta",
    "x_ref",
    "y_ref",
    "theta_ref",
    "S_l",
    "Psi",
    "S_z",
    "period",
    "mpc_iters",
    "mpc_status",
    "mpc_ms",
]
JOINTS = [f"leg{j}_q{k}" for j in range(1, 7) for k in range(1, 5)]
SUMMARY_KEYS = {
    "mode",
    "scene",
    "duration_s",
    "settle_time_s",
    "rms_position_error_m",
    "max_position_error_m",
    "final_position_error_m",
    "rms_heading_error_rad",
    "time_to_converge_s",
    "joint_limit_violations",
    "max_joint_limit_excess_rad",
    "max_stretch_m",
    "command_clamps",
    "mpc_ms_median",
    "mpc_ms_p99",
    "mpc_fallbacks",
    "wall_time_s",
    "real_time_factor",
    "fell",
}


def test_kinematic_outputs(tmp_path):
    s = with_overrides(load_scenario("paper_kinematic"), run={"duration": 3.0})
    out = tmp_path / "run"
    summary, _ = run_scenario(s, out)
    with open(out / "timeseries.csv") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    expected = (
        HEADER_START
        + JOINTS
        + [c + "_cmd" for c in JOINTS]
        + [f"leg{j}_suction" for j in range(1, 7)]
    )
    assert header == expected
    assert len(rows) - 1 == 300  # one row per 10 ms control step
    t = np.array([float(r[0]) for r in rows[1:]])
    assert np.allclose(np.diff(t), 0.01)
    on_disk = json.loads((out / "summary.json").read_text())
    assert SUMMARY_KEYS <= set(on_disk)
    assert on_disk["mode"] == "kinematic" and math.isclose(on_disk["duration_s"], 3.0)
    for name in ("trajectory", "errors", "joints", "strides", "feasible_region"):
        png = out / f"{name}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert summary["joint_limit_violations"] == on_disk["joint_limit_violations"]


def test_physics_video_has_the_frames_of_its_duration(tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")
    s = with_overrides(load_scenario("paper"), run={"duration": 1.0, "video": True})
    out = tmp_path / "v"
    summary, _ = run_scenario(s, out, plots=False)
    reader = imageio_ffmpeg.read_frames(str(out / "video.mp4"))
    meta = next(reader)
    frames = [np.frombuffer(f, np.uint8) for f in reader]
    w, h = meta["size"]
    assert (w, h) == (s.video.width, s.video.height)
    assert meta["fps"] == pytest.approx(s.video.fps)
    # A frame at t = 0 and one every 1/fps s up to the end: floor(T fps) + 1.
    assert len(frames) == math.floor(1.0 * s.video.fps) + 1
    assert summary["video_frames"] == len(frames)
    img = frames[-1].reshape(h, w, 3)
    assert img.std() > 5.0  # not a blank frame


def test_existing_foreign_directory_is_refused(tmp_path):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    s = with_overrides(load_scenario("paper_kinematic"), run={"duration": 0.5})
    with pytest.raises(ScenarioError, match="not a previous run"):
        run_scenario(s, out, plots=False)
    assert (out / "notes.txt").read_text() == "keep me"
    # A previous run's directory is replaced.
    prev = tmp_path / "prev"
    run_scenario(s, prev, plots=False)
    run_scenario(s, prev, plots=False)
    assert (prev / "summary.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_cli_exit_codes(tmp_path, capsys):
    assert main(["list"]) == 0
    assert "paper_kinematic" in capsys.readouterr().out
    # Unconstrained: outputs written, the violation said on stderr, exit code 3.
    out = tmp_path / "u"
    code = main(["run", "paper_unconstrained", "--out", str(out), "--quiet", "--no-plots"])
    err = capsys.readouterr().err
    assert code == 3 and "joint-limit violations" in err
    assert (out / "summary.json").exists()
    # Bad input: exit 2, one line, no output directory.
    bad = tmp_path / "bad"
    assert main(["run", "no_such_scenario", "--out", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert "unknown scenario" in err and "\n" not in err
    assert not bad.exists()
    assert main(["run", "paper_kinematic", "--duration", "-1", "--out", str(bad)]) == 2
    assert "--duration" in capsys.readouterr().err
    assert not bad.exists()


def test_view_without_a_display_says_so(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", "paper"]) == 2
    assert "no display" in capsys.readouterr().err


def test_a_run_without_working_gl_still_completes(tmp_path, monkeypatch, capsys):
    import welch_sim.video as video

    class Broken:
        def __init__(self, *a, **k):
            raise RuntimeError("gladLoadGL error")

    monkeypatch.setattr(video, "VideoRecorder", Broken)
    s = with_overrides(load_scenario("paper"), run={"duration": 0.3, "video": True})
    summary, out = run_scenario(s, tmp_path / "r", plots=False)
    assert "gladLoadGL" in summary["video_error"]
    assert not (out / "video.mp4").exists() and (out / "timeseries.csv").exists()
    assert "no video" in capsys.readouterr().err


def test_overrides_are_validated_like_the_file():
    s = load_scenario("paper_kinematic")
    with pytest.raises(ScenarioError, match="run.duration"):
        with_overrides(s, run={"duration": -1.0})
    with pytest.raises(ScenarioError, match="run.mode"):
        with_overrides(s, run={"mode": "fast"})
    with pytest.raises(ScenarioError, match="did you mean 'n_p'"):
        with_overrides(s, controller={"n_pp": 3})
    assert with_overrides(s, initial={"pose": (0.1, 0.2, 0.3)}).initial.pose == (0.1, 0.2, 0.3)


# ---- where the outputs go (README, "Where outputs go, and Ctrl-C") ------------------------
RUN_ARGS = ["--duration", "0.3", "--no-plots", "--quiet"]


def _snapshot(d):
    """Every file under ``d`` with its bytes (hidden ones included)."""
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _hidden(d):
    return [p.name for p in d.iterdir() if p.name.startswith(".") and p.name != ".welch-sim-run"]


def _no_run(monkeypatch):
    """Make a simulation an error: the checks below must come before any."""
    import welch_sim.runner

    def refuse(*a, **k):
        raise AssertionError("the run started before --out was checked")

    monkeypatch.setattr(welch_sim.runner, "run_loop", refuse)


@pytest.mark.parametrize("force", [False, True])
def test_a_directory_of_other_files_is_refused_force_or_not(tmp_path, capsys, monkeypatch, force):
    """The scenario and its reference in D, --out D: refused, D untouched."""
    d = tmp_path / "D"
    d.mkdir()
    (d / "s.toml").write_text('[run]\nmode = "kinematic"\n')
    (d / "ref.csv").write_text("t,x,y\n0,0,0\n10,1,0\n")
    before = _snapshot(d)
    _no_run(monkeypatch)
    args = ["run", str(d / "s.toml"), "--out", str(d), *RUN_ARGS] + (["--force"] if force else [])
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--out" in err and "ref.csv" in err and "s.toml" in err
    assert _snapshot(d) == before


def test_force_replaces_a_previous_runs_files_only(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "paper_kinematic", "--out", str(out), "--duration", "0.3", "--quiet"]) == 0
    assert (out / "trajectory.png").exists()
    (out / "notes.txt").write_text("mine")
    kept = _snapshot(out)
    # Without --force: refused, nothing changed.
    assert main(["run", "paper_kinematic", "--out", str(out), *RUN_ARGS]) == 2
    err = capsys.readouterr().err
    assert "notes.txt" in err and "--force" in err
    assert _snapshot(out) == kept
    # With --force: the run's files replaced, the plots of the old run (not written by
    # this one) removed, notes.txt kept byte for byte.
    assert main(["run", "paper_kinematic", "--out", str(out), *RUN_ARGS, "--force"]) == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert not (out / "trajectory.png").exists()
    assert (out / "summary.json").read_bytes() != kept["summary.json"]  # a new wall time
    marker = (out / ".welch-sim-run").read_text().splitlines()[1:]
    assert sorted(marker) == ["periods.csv", "summary.json", "timeseries.csv"]
    assert not _hidden(out)
    # Now the marker lists the run's files: the next run replaces them with no --force
    # needed for them, and notes.txt still asks for it.
    assert main(["run", "paper_kinematic", "--out", str(out), *RUN_ARGS]) == 2
    # A file of another's with the name of an output is never overwritten.
    (out / "video.mp4").write_bytes(b"not ours")
    assert main(["run", "paper_kinematic", "--out", str(out), *RUN_ARGS, "--force"]) == 2
    assert "video.mp4" in capsys.readouterr().err
    assert (out / "video.mp4").read_bytes() == b"not ours"


def test_out_dot_in_an_empty_directory_writes_there(tmp_path, monkeypatch):
    here = tmp_path / "here"
    here.mkdir()
    inode = here.stat().st_ino
    monkeypatch.chdir(here)
    assert main(["run", "paper_kinematic", "--out", ".", *RUN_ARGS]) == 0
    assert (here / "summary.json").exists() and len(_rows(here / "timeseries.csv")) == 30
    # The directory itself was written into, never replaced (so a mount point or the
    # working directory works), and nothing is left beside or inside it.
    assert here.stat().st_ino == inode
    assert not _hidden(here) and [p.name for p in tmp_path.iterdir()] == ["here"]
    assert main(["run", "paper_kinematic", "--out", ".", *RUN_ARGS]) == 0  # a previous run


def test_a_symlinked_out_is_followed(tmp_path):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    for _ in range(2):  # new, then a previous run's
        assert main(["run", "paper_kinematic", "--out", str(link), *RUN_ARGS]) == 0
        assert link.is_symlink() and link.resolve() == real.resolve()
        assert (real / "summary.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "real"]
    assert not _hidden(real)


def test_unusable_out_is_refused_before_the_run(tmp_path, capsys, monkeypatch):
    _no_run(monkeypatch)
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "nowhere")
    afile = tmp_path / "afile"
    afile.write_text("x")
    for out, what in [
        (dangling, "symlink"),
        (afile, "not a directory"),
        (afile / "sub", "cannot write there"),
    ]:
        assert main(["run", "paper_kinematic", "--out", str(out), *RUN_ARGS]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and what in err and str(out) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile", "dangling"]
    assert afile.read_text() == "x"


def _rows(path):
    with open(path) as fh:
        return list(csv.reader(fh))[1:]


# ---- names that would leave runs/ ------------------------------------------------------------
@pytest.mark.parametrize("name", ["/abs/dir", "../../x", "..", ".", "a/b", "a\\b", "", "tab\there"])
def test_a_scenario_name_that_leaves_runs_is_refused(tmp_path, capsys, monkeypatch, name):
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "s.toml"
    path.write_text(f'name = {json.dumps(name)}\n[run]\nmode = "kinematic"\nduration = 0.3\n')
    assert main(["run", str(path), "--no-plots", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(path) in err and ": name:" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


@pytest.mark.parametrize("name", ["..", ".", "a\\b"])
def test_a_sweep_name_that_leaves_runs_sweeps_is_refused(name):
    from welch_sim.sweep import sweep_from_dict

    with pytest.raises(ScenarioError, match="sweep.toml: name: must be one directory name"):
        sweep_from_dict({"name": name, "base": "paper_kinematic"}, source="sweep.toml")


def test_a_killed_runs_hidden_directory_is_removed_by_the_next_run(tmp_path):
    """A run killed while writing leaves its hidden directory; the next run into the same
    --out deletes it once its process is gone, and leaves a live run's alone."""
    from welch_sim.outputs import TMP_PREFIX, discard_output_dir, open_output_dir

    child = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"],
        capture_output=True,
        text=True,
        check=True,
    )
    dead = int(child.stdout)  # that process has exited
    abandoned = tmp_path / f"{TMP_PREFIX}{dead}-x1"
    live = tmp_path / f"{TMP_PREFIX}{os.getpid()}-x2"
    unnamed = tmp_path / f"{TMP_PREFIX}x3"
    for d in (abandoned, live, unnamed):
        d.mkdir()
        (d / "timeseries.csv").write_text("t\n")
    od = open_output_dir(tmp_path)
    assert not abandoned.exists()
    assert live.is_dir() and unnamed.is_dir()
    assert od.tmp.name.startswith(f"{TMP_PREFIX}{os.getpid()}-")
    discard_output_dir(od)
    assert not od.tmp.exists() and live.is_dir()
