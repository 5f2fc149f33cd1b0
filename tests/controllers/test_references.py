"""Reference trajectories: the paper's Eq. 21, analytic shapes, polylines and CSV files."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from controllers.exceptions import TrajectoryError
from controllers.params import REPO_ROOT
from controllers.references import (
    CircleReference,
    CsvReference,
    FigureEightReference,
    LineReference,
    PaperReference,
    PolylineReference,
    Reference,
    reference_from_config,
)


def eq21(t):
    """Eq. 21 written out independently (positions only)."""
    if t <= 30:
        return 0.15 * t, 1.5 * math.cos(math.pi * t / 15)
    x30, y30 = 4.5, 1.5 * math.cos(2 * math.pi)
    if t <= 40:
        return x30 + 0.30 * (t - 30), y30
    return x30 + 3.0, y30 - 0.25 * (t - 40)


def fd_velocity(ref: Reference, t, h=1e-6):
    p1, p0 = ref.pose(t + h), ref.pose(t - h)
    return (p1 - p0) / (2 * h)


ALL = {
    "paper": PaperReference(),
    "line": LineReference([0.5, -1.0], [0.2, 0.1], duration=12.0),
    "line_fixed": LineReference([0.0, 0.0], [0.0, -0.2], heading=0.7, duration=5.0),
    "circle": CircleReference([1.0, 2.0], 0.8, 25.0, 40.0, directed=True, phase=0.4),
    "circle_cw": CircleReference([0.0, 0.0], 1.2, 30.0, 30.0, directed=True, clockwise=True),
    "circle_fixed": CircleReference([0.0, 0.0], 1.0, 20.0, 20.0, directed=False, heading=-0.3),
    "eight": FigureEightReference([0.0, 1.0], 1.5, 0.6, 40.0, 80.0, directed=True),
    "eight_fixed": FigureEightReference([0.0, 0.0], 1.0, 0.5, 30.0, 30.0, directed=False),
}
SMOOTH_HEADING = [
    "line",
    "line_fixed",
    "circle",
    "circle_cw",
    "circle_fixed",
    "eight",
    "eight_fixed",
]


def test_paper_reference_positions_follow_eq21():
    ref = PaperReference()
    assert (ref.t_start, ref.t_end) == (0.0, 50.0)
    for t in np.linspace(0, 50, 137):
        x, y = eq21(t)
        np.testing.assert_allclose(ref.pose(t)[:2], [x, y], atol=1e-12)


def test_paper_reference_heading_is_the_travel_direction_up_to_30s_then_zero():
    ref = PaperReference()
    t = np.linspace(0.05, 29.95, 200)
    v = fd_velocity(ref, t)
    np.testing.assert_allclose(ref.pose(t)[:, 2], np.arctan2(v[:, 1], v[:, 0]), atol=1e-8)
    assert np.all(ref.pose(np.linspace(30.001, 50, 50))[:, 2] == 0.0)
    # No jump in value at t = 30 (Ydot(30) = 0), only in its rate.
    assert abs(ref.pose(30.0)[2]) < 1e-12
    assert ref.sample(29.999)[1][2] == pytest.approx(-1.5 * (math.pi / 15) ** 2 / 0.15, rel=1e-3)


@pytest.mark.parametrize("name", list(ALL))
def test_velocity_is_the_derivative_of_the_pose(name):
    ref = ALL[name]
    t = np.linspace(ref.t_start + 0.01, ref.t_end - 0.01, 301)
    if name == "paper":
        t = t[(np.abs(t - 30) > 0.01) & (np.abs(t - 40) > 0.01)]
    _, vel = ref.sample(t)
    np.testing.assert_allclose(vel, fd_velocity(ref, t), atol=1e-6)


@pytest.mark.parametrize("name", [*SMOOTH_HEADING, "paper"])
def test_heading_is_continuous(name):
    ref = ALL[name]
    t = np.linspace(ref.t_start, ref.t_end, 20001)
    th = ref.pose(t)[:, 2]
    step = np.max(np.abs(np.diff(th)))
    rate = np.max(np.abs(ref.sample(t)[1][:, 2]))
    assert step <= rate * (t[1] - t[0]) * 1.01 + 1e-12


@pytest.mark.parametrize("name", ["paper", "line", "circle", "circle_cw", "eight"])
def test_directed_heading_is_along_the_velocity(name):
    ref = ALL[name]
    assert ref.directed
    t = np.linspace(ref.t_start + 0.02, min(ref.t_end, 29.9) - 0.02, 500)
    pose, vel = ref.sample(t)
    ang = np.angle(np.exp(1j * (pose[:, 2] - np.arctan2(vel[:, 1], vel[:, 0]))))
    np.testing.assert_allclose(ang, 0.0, atol=1e-9)


@pytest.mark.parametrize("name", ["line_fixed", "circle_fixed", "eight_fixed"])
def test_undirected_heading_is_fixed(name):
    ref = ALL[name]
    assert not ref.directed
    th = ref.pose(np.linspace(ref.t_start, ref.t_end, 50))[:, 2]
    assert np.all(th == th[0])


def test_figure_eight_heading_equals_the_unwrapped_tangent():
    ref = ALL["eight"]
    t = np.linspace(0.0, ref.t_end, 40001)
    vel = ref.sample(t)[1]
    unwrapped = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    np.testing.assert_allclose(ref.pose(t)[:, 2], unwrapped, atol=1e-9)
    # it does cross the branch cut of atan2, so unwrapping matters
    assert unwrapped.min() < -math.pi


def test_circle_geometry():
    ref = ALL["circle"]
    t = np.linspace(0, 40, 100)
    p = ref.pose(t)
    np.testing.assert_allclose(np.hypot(p[:, 0] - 1.0, p[:, 1] - 2.0), 0.8, atol=1e-12)
    np.testing.assert_allclose(ref.pose(25.0)[:2], ref.pose(0.0)[:2], atol=1e-12)
    assert ref.pose(25.0)[2] - ref.pose(0.0)[2] == pytest.approx(2 * math.pi)
    cw = ALL["circle_cw"]
    assert cw.pose(30.0)[2] - cw.pose(0.0)[2] == pytest.approx(-2 * math.pi)


def test_sample_is_vectorised_and_holds_outside_the_span():
    ref = ALL["circle"]
    t = np.array([[0.0, 1.0, 2.0], [3.0, 4.0, 5.0]])
    pose, vel = ref.sample(t)
    assert pose.shape == (2, 3, 3) and vel.shape == (2, 3, 3)
    np.testing.assert_allclose(pose[1, 2], ref.pose(5.0))
    pose_after, vel_after = ref.sample(np.array([ref.t_end + 3.0]))
    np.testing.assert_allclose(pose_after[0], ref.pose(ref.t_end))
    assert np.all(vel_after == 0.0)
    pose_before, vel_before = ref.sample(-1.0)
    np.testing.assert_allclose(pose_before, ref.pose(0.0))
    assert np.all(vel_before == 0.0)


def test_polyline_walks_waypoints_at_constant_speed():
    wp = [[0, 0], [1, 0], [1, 2], [-1, 2]]
    ref = PolylineReference(wp, speed=0.5, directed=True)
    lengths = [1.0, 2.0, 2.0]
    t_knots = np.concatenate([[0], np.cumsum(lengths) / 0.5])
    assert ref.t_end == pytest.approx(10.0)
    np.testing.assert_allclose(ref.pose(t_knots)[:, :2], wp, atol=1e-12)
    t = np.linspace(0.01, 9.99, 400)
    t = t[np.min(np.abs(t[:, None] - t_knots[None]), axis=1) > 1e-3]
    vel = ref.sample(t)[1]
    np.testing.assert_allclose(np.hypot(vel[:, 0], vel[:, 1]), 0.5, atol=1e-12)
    # directed: heading of the segment, turning the short way (0 -> pi/2 -> pi)
    np.testing.assert_allclose(ref.pose([0.5, 3.0, 8.0])[:, 2], [0, math.pi / 2, math.pi])
    fixed = PolylineReference(wp, speed=0.5, directed=False, heading=0.25)
    assert np.all(fixed.pose(t)[:, 2] == 0.25)


def test_polyline_turn_is_the_shortest_way():
    ref = PolylineReference([[0, 0], [1, 0], [1, -1], [0, -1], [0, 0]], speed=1.0)
    np.testing.assert_allclose(
        ref.pose([0.5, 1.5, 2.5, 3.5])[:, 2], np.array([0, -0.5, -1, -1.5]) * np.pi
    )


@pytest.mark.parametrize(
    "wp",
    [[[0, 0]], [[0, 0], [0, 0]], "abc", [[0, 0], [1, float("nan")]]],
)
def test_polyline_rejects_bad_waypoints(wp):
    with pytest.raises(TrajectoryError, match="waypoints"):
        PolylineReference(wp, speed=1.0)


# ---- CSV ------------------------------------------------------------------------------
def write(tmp_path: Path, text: str, name="ref.csv") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_csv_with_theta_interpolates_linearly(tmp_path):
    p = write(tmp_path, "# a comment\nt,x,y,theta\n0,0,0,3.0\n1,1,0,-3.0\n3,1,2,-2.9\n")
    ref = CsvReference.from_file(p)
    assert not ref.directed and (ref.t_start, ref.t_end) == (0.0, 3.0)
    np.testing.assert_allclose(ref.pose(0.5)[:2], [0.5, 0.0])
    np.testing.assert_allclose(ref.pose(2.0)[:2], [1.0, 1.0])
    # theta unwrapped: 3.0 -> -3.0 is a turn of 2 pi - 6 = +0.283 rad
    assert ref.pose(1.0)[2] == pytest.approx(-3.0 + 2 * math.pi)
    np.testing.assert_allclose(ref.sample(0.5)[1], [1.0, 0.0, 2 * math.pi - 6.0])


def test_csv_without_theta_heads_along_the_path(tmp_path):
    t = np.linspace(0, 10, 201)
    x, y = np.cos(0.5 * t), np.sin(0.5 * t)  # CCW circle, tangent = 0.5 t + pi/2
    rows = "\n".join(f"{a:.12f},{b:.12f},{c:.12f}" for a, b, c in zip(t, x, y, strict=True))
    ref = CsvReference.from_file(write(tmp_path, "t,x,y\n" + rows))
    assert ref.directed
    np.testing.assert_allclose(ref.pose(t[1:-1])[:, 2], 0.5 * t[1:-1] + math.pi / 2, atol=2e-3)


def test_csv_extra_columns_and_order(tmp_path):
    ref = CsvReference.from_file(write(tmp_path, "y,speed,t,x\n0,9,0,0\n2,9,1,1\n"))
    np.testing.assert_allclose(ref.pose(0.5)[:2], [0.5, 1.0])


@pytest.mark.parametrize(
    ("text", "row", "what"),
    [
        ("t,x,y\n0,0,0\n1,1,0\n1,2,0\n", 4, "not greater"),
        ("t,x,y\n0,0,0\n2,1,0\n1,2,0\n", 4, "not greater"),
        ("t,x,y\n0,0,0\n1,nan,0\n", 3, "finite"),
        ("t,x,y\n0,0,0\n1,abc,0\n", 3, "not a number"),
        ("t,x,y\n0,0,0\n1,1\n", 3, "no value"),
        ("t,x,y\n0,0,0\n", None, "at least 2"),
        ("t,x\n0,0\n1,1\n", 1, "lacks column"),
        ("", None, "empty"),
        ("# only a comment\n\n", None, "empty"),
    ],
)
def test_csv_rejects_bad_files_with_one_line_naming_file_and_row(tmp_path, text, row, what):
    p = write(tmp_path, text, name="bad_ref.csv")
    with pytest.raises(TrajectoryError) as exc:
        CsvReference.from_file(p)
    msg = str(exc.value)
    assert "\n" not in msg
    assert str(p) in msg
    assert what in msg
    if row is not None:
        assert f"row {row}" in msg


def test_csv_missing_column_names_it(tmp_path):
    with pytest.raises(TrajectoryError, match=r"lacks column\(s\) y"):
        CsvReference.from_file(write(tmp_path, "t,x\n0,0\n1,1\n"))


def test_csv_unreadable_file(tmp_path):
    with pytest.raises(TrajectoryError, match="cannot be read"):
        CsvReference.from_file(tmp_path / "missing.csv")
    with pytest.raises(TrajectoryError, match="cannot be read"):
        CsvReference.from_file(tmp_path)  # a directory


# ---- from config ----------------------------------------------------------------------
def test_reference_from_config_builds_each_type(tmp_path):
    write(tmp_path, "t,x,y\n0,0,0\n1,1,0\n", name="traj.csv")
    cases = {
        "paper": ({"type": "paper"}, PaperReference),
        "line": (
            {"type": "line", "start": [0, 0], "velocity": [0.1, 0], "duration": 5},
            LineReference,
        ),
        "circle": (
            {"type": "circle", "radius": 1.0, "period": 20, "duration": 20, "directed": False},
            CircleReference,
        ),
        "eight": (
            {
                "type": "figure_eight",
                "half_width": 1,
                "half_height": 0.5,
                "period": 30,
                "duration": 30,
            },
            FigureEightReference,
        ),
        "polyline": (
            {"type": "polyline", "waypoints": [[0, 0], [1, 1]], "speed": 0.2, "directed": True},
            PolylineReference,
        ),
        "csv": ({"type": "csv", "path": "traj.csv"}, CsvReference),
    }
    for cfg, cls in cases.values():
        ref = reference_from_config(cfg, base_dir=tmp_path)
        assert isinstance(ref, cls)
        assert ref.t_end > ref.t_start
    line = reference_from_config(cases["line"][0])
    np.testing.assert_allclose(line.pose(5.0), [0.5, 0.0, 0.0])
    circle = reference_from_config(cases["circle"][0])
    assert not circle.directed


@pytest.mark.parametrize(
    ("cfg", "key", "allowed"),
    [
        ({"type": "spiral"}, "type", "paper, line, circle, figure_eight, polyline, csv"),
        ({}, "type", "paper, line"),
        ({"type": "paper", "speed": 1}, "speed", "allowed: type"),
        (
            {"type": "line", "start": [0, 0], "velocity": [1, 0], "duration": 1, "radius": 2},
            "radius",
            "start, velocity, duration, heading",
        ),
        ({"type": "line", "start": [0, 0], "velocity": [1, 0]}, "duration", "required"),
        ({"type": "circle", "radius": -1, "period": 1, "duration": 1}, "radius", "> 0"),
        (
            {"type": "circle", "radius": 1, "period": 1, "duration": 1, "directed": 1},
            "directed",
            "true or false",
        ),
        ({"type": "line", "start": [0], "velocity": [1, 0], "duration": 1}, "start", "[x, y]"),
        ({"type": "polyline", "waypoints": [[0, 0], [1]], "speed": 1}, "waypoints", "[x, y]"),
        ({"type": "csv", "path": 3}, "path", "path"),
    ],
)
def test_reference_from_config_errors_name_key_and_allowed(cfg, key, allowed):
    with pytest.raises(TrajectoryError) as exc:
        reference_from_config(cfg, source="scn.toml: reference")
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"scn.toml: reference.{key}: ")
    assert allowed in msg


def test_csv_config_path_relative_to_base_dir(tmp_path):
    sub = tmp_path / "data"
    sub.mkdir()
    write(sub, "t,x,y\n0,0,0\n2,0,1\n", name="r.csv")
    ref = reference_from_config({"type": "csv", "path": "data/r.csv"}, base_dir=tmp_path)
    np.testing.assert_allclose(ref.pose(1.0)[:2], [0.0, 0.5])
    with pytest.raises(TrajectoryError, match="r.csv"):
        reference_from_config({"type": "csv", "path": "r.csv"}, base_dir=tmp_path)


def test_figure_eight_size_is_its_bounding_box():
    ref = reference_from_config(
        {
            "type": "figure_eight",
            "center": [1.0, -1.0],
            "size": [2.0, 1.0],
            "period": 40.0,
            "duration": 40.0,
        }
    )
    p = ref.pose(np.linspace(0.0, 40.0, 40001))
    np.testing.assert_allclose([p[:, 0].min(), p[:, 0].max()], [0.0, 2.0], atol=1e-6)
    np.testing.assert_allclose([p[:, 1].min(), p[:, 1].max()], [-1.5, -0.5], atol=1e-6)
    with pytest.raises(TrajectoryError, match="reference.size: is required .* or both"):
        reference_from_config(
            {
                "type": "figure_eight",
                "size": [2.0, 1.0],
                "half_width": 1.0,
                "period": 4,
                "duration": 4,
            }
        )


def test_every_shipped_scenario_reference_builds():
    files = sorted((REPO_ROOT / "scenarios").glob("*.toml"))
    for f in files:
        table = tomllib.loads(f.read_text()).get("reference", {"type": "paper"})
        ref = reference_from_config(table, base_dir=f.parent, source=f"{f} [reference]")
        assert ref.t_end > ref.t_start


def test_csv_tangent_heading_is_held_while_the_path_stands_still(tmp_path):
    text = "t,x,y\n0,0,0\n1,0,1\n2,0,1\n3,0,1\n4,-1,1\n"
    ref = CsvReference.from_file(write(tmp_path, text))
    th = ref.pose(np.array([0.0, 2.0, 3.0, 4.0]))[:, 2]
    # up (+pi/2) while moving, held while still, central difference at t = 3, then -x (pi)
    np.testing.assert_allclose(th[:2], [math.pi / 2, math.pi / 2], atol=1e-12)
    assert th[2] == pytest.approx(math.pi, abs=1e-12) and th[3] == pytest.approx(math.pi)


# ---- time_scale ------------------------------------------------------------------------
def test_a_time_scaled_reference_walks_the_same_path_k_times_slower():
    k = 3.0
    ref = reference_from_config({"type": "paper", "time_scale": k})
    assert ref.t_start == 0.0 and ref.t_end == pytest.approx(150.0)
    for t in (0.0, 7.3, 45.0, 89.9, 95.0, 121.0, 150.0):
        assert ref.pose(t)[:2] == pytest.approx(eq21(t / k), abs=1e-12)
    # The velocity is the derivative of the scaled pose (1/k of the base's).
    for t in (12.0, 100.0, 130.0):
        vel = ref.sample(t)[1]
        assert vel == pytest.approx(fd_velocity(ref, t), abs=1e-6)
        assert vel == pytest.approx(PaperReference().sample(t / k)[1] / k, rel=1e-9)
    assert ref.directed


def test_a_time_scale_starts_at_the_reference_start_and_1_is_the_reference_itself():
    cfg = {"type": "line", "start": [0.0, 0.0], "velocity": [0.2, 0.0], "duration": 10.0}
    base = reference_from_config(cfg)
    assert type(reference_from_config({**cfg, "time_scale": 1})) is type(base)
    fast = reference_from_config({**cfg, "time_scale": 0.5})
    assert fast.t_end == pytest.approx(5.0)
    assert fast.pose(5.0) == pytest.approx(base.pose(10.0))


@pytest.mark.parametrize("bad", [0, -1.0, 101.0, float("nan"), True, "3", [3.0]])
def test_a_bad_time_scale_is_refused_naming_the_key_and_range(bad):
    with pytest.raises(
        TrajectoryError, match=r"reference.time_scale: must be a number > 0 and <= 100"
    ):
        reference_from_config({"type": "paper", "time_scale": bad}, source="s.toml: reference")
