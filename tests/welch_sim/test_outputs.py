"""What a run writes: CSV header, summary keys, plots, video, CLI exit codes."""

from __future__ import annotations

import csv
import json
import math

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
        run_scenario(s, out)
    assert (out / "notes.txt").read_text() == "keep me"
    # A previous run's directory is replaced.
    prev = tmp_path / "prev"
    run_scenario(s, prev)
    run_scenario(s, prev)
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
