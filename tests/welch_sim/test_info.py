"""``welch-sim info``."""

from __future__ import annotations

import json
import math

import pytest

from controllers.geometry import RobotGeometry
from welch_sim.cli import main

KEYS = {
    "s_hor_max_m",
    "reference_stride_m",
    "sz_range_rad",
    "n_periods",
    "period_min_s",
    "period_max_s",
}


def run_json(capsys, *args):
    assert main(["info", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize("args", [(), ("paper",)], ids=["default", "named"])
def test_paper_reference_figures(capsys, args):
    """The default scenario and ``info paper``: figures from Table 1 and Eq. 21 directly."""
    info = run_json(capsys, *args)
    assert KEYS <= set(info)
    g = RobotGeometry.from_params()
    closed = g.l1 + math.sqrt(g.l2**2 + 2 * g.l2 * g.l3 * math.sin(g.joint_upper[2]))
    assert info["s_hor_max_m"] == pytest.approx(closed, rel=1e-12)
    L = info["reference_stride_m"]
    assert 0.0 < L < 2 * closed
    lo, hi = info["sz_range_rad"]
    assert lo < 0.0 < hi
    # Eq. 21: speed between 0.15 and sqrt(0.15^2 + (0.1 pi)^2) m/s on the first piece,
    # 0.30 and 0.25 m/s after; a stride's arc is at least its chord L.
    v_max = math.hypot(0.15, 0.1 * math.pi)
    assert L / v_max <= info["period_max_s"] <= 1.05 * L / 0.15
    assert 0.0 < info["period_min_s"] <= info["period_max_s"]
    # chords never exceed the path length: (n - 1) L <= length
    n = info["n_periods"]
    t = [50.0 * k / 20000 for k in range(20001)]
    pts = [(0.15 * s, 1.5 * math.cos(math.pi * s / 15)) if s <= 30 else None for s in t]
    length_1 = sum(math.dist(a, b) for a, b in zip(pts[:12000], pts[1:12001], strict=True))
    length = length_1 + 3.0 + 2.5
    assert (n - 1) * L <= length + 1e-9
    assert n * L >= 0.97 * length


def test_text_output(capsys):
    assert main(["info"]) == 0
    out = capsys.readouterr().out
    for word in ("S_hor,max", "Eq. 16", "S_z extent", "stride periods", "T_sp"):
        assert word in out


def test_scenario_file_with_a_line_reference(tmp_path, capsys):
    scn = tmp_path / "line.toml"
    scn.write_text(
        'name = "x"\n[reference]\ntype = "line"\nstart = [0.0, 0.0]\n'
        "velocity = [0.2, 0.0]\nduration = 10.0\n"
    )
    info = run_json(capsys, str(scn))
    L = info["reference_stride_m"]
    n_full = math.floor(2.0 / L)
    assert info["n_periods"] == n_full + 1
    assert info["period_max_s"] == pytest.approx(L / 0.2, abs=1e-8)
    assert info["period_min_s"] == pytest.approx(10.0 - n_full * L / 0.2, abs=1e-8)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('name = "x"\n', "reference: is missing"),
        ('[reference]\ntype = "spiral"\n', "reference.type: must be one of paper, line"),
        ("[reference\n", "invalid TOML"),
    ],
)
def test_bad_scenarios_exit_2_with_one_line(tmp_path, capsys, text, match):
    scn = tmp_path / "bad.toml"
    scn.write_text(text)
    assert main(["info", str(scn)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and str(scn) in err and match in err


def test_missing_scenario(capsys):
    assert main(["info", "no_such_scenario"]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_run_figures_include_the_controllers_margins(capsys):
    info = run_json(capsys, "paper")
    # The MPC's stretch/yaw margins shrink the feasible region, so Eq. 16's mean too.
    assert info["run_reference_stride_m"] < info["reference_stride_m"]
    # Periods on the 10 ms grid: whole numbers of ticks.
    for key in ("run_period_min_s", "run_period_max_s"):
        assert abs(info[key] / 0.01 - round(info[key] / 0.01)) < 1e-6


def test_info_shows_the_servo_speed_bound(capsys):
    from controllers.geometry import RobotGeometry
    from controllers.servo import ServoSpeeds, shortest_period

    info = run_json(capsys)
    speeds = info["servo_speed_rad_s"]
    stride = info["run_reference_stride_m"]
    full = shortest_period(RobotGeometry.from_params(), (stride, 0, 0), ServoSpeeds(speeds, 1.0))
    assert info["servo_period_min_s"] == pytest.approx(full, rel=1e-9)
    assert info["servo_period_min_headroom_s"] == pytest.approx(full / info["servo_headroom"])
    v = stride / info["servo_period_min_headroom_s"]
    assert info["servo_max_reference_speed_m_s"] == pytest.approx(v)
    # The paper's periods (0.5 s at the shortest) are shorter than the servos allow.
    assert info["run_period_min_s"] < info["servo_period_min_headroom_s"]
    assert info["servo_reference_too_fast"] is True


def test_a_plan_driven_scenario_prints_no_stride_periods(capsys):
    import json as _json

    from welch_sim.scenario import load_scenario

    policy = load_scenario("floor_to_wall").plugin.policy
    assert main(["info", "floor_to_wall"]) == 0
    text = capsys.readouterr().out
    assert f"the joint-level policy {policy!r} drives the run" in text
    for line in ("T_sp min / max", "a run with the controller's margins", "servo speed bound"):
        assert line not in text
    assert main(["info", "floor_to_wall", "--json"]) == 0
    info = _json.loads(capsys.readouterr().out)
    assert info["n_periods"] is None and "run_n_periods" not in info
