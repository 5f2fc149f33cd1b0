"""Bad input found by trying the CLI as a new user would: one line, exit 2, nothing written;
and runs whose MPC mostly fell back are flagged (exit 3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from controllers.exceptions import TrajectoryError
from controllers.limb import stretch_yaw
from controllers.references import CsvReference
from welch_sim.app import run_scenario, unsafe_reasons
from welch_sim.cli import main
from welch_sim.exceptions import ScenarioError
from welch_sim.runner import check_margins, make_controller, make_geometry, prepare
from welch_sim.scenario import load_scenario, with_overrides

REPO = Path(__file__).resolve().parents[2]


def _refused(tmp_path, capsys, text: str, name="s.toml") -> str:
    """Run a scenario file through the CLI: exit 2, one line naming the file, no output."""
    scen = tmp_path / name
    scen.write_bytes(text.encode("latin-1") if isinstance(text, str) else text)
    out = tmp_path / "out"
    before = sorted(p.name for p in tmp_path.iterdir())
    code = main(["run", str(scen), "--out", str(out), "--no-plots", "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert "\n" not in err and str(scen) in err
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written
    return err


KIN = '[run]\nmode = "kinematic"\nduration = 1.0\n'


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('description = "caf\xe9"\n', "is not UTF-8 text (byte 0xe9"),
        (KIN + "[controller]\nn_p = 1000000000\n", "controller.n_p: must be in [1, 1000]"),
        (
            "[run]\nduration = 1.0\n[controller]\nts = 1e-7\n[physics]\ntimestep = 1e-7\n",
            "physics.timestep: must be in [1e-05, 0.01] s",
        ),
        ("[run]\nduration = 1.0\n[physics]\nsettle = 1e9\n", "physics.settle: must be in [0, 10]"),
        (KIN + "[controller]\nq_weight = [1e300, 10.0, 10.0]\n", "controller.q_weight"),
        (KIN + "[controller]\nreference_stride_m = 10.0\n", "controller.reference_stride_m"),
        (KIN + "[controller]\nstretch_margin = 1.0\n", "controller.stretch_margin: must be in"),
        (KIN + "[controller]\nyaw_margin = 10.0\n", "controller.yaw_margin: must be in"),
        (
            KIN + '[reference]\ntype = "paper"\ntime_scale = 0.0\n',
            "reference.time_scale: must be a number > 0 and <= 100",
        ),
        (KIN + "[gait]\nlanding_hold = -1.0\n", "gait.landing_hold: must be >= 0"),
    ],
)
def test_bad_values_exit_2_with_one_line_naming_file_and_key(tmp_path, capsys, text, fragment):
    assert fragment in _refused(tmp_path, capsys, text)


def test_margin_ranges_are_where_the_nominal_stance_leaves_the_bounds():
    s = load_scenario("paper_kinematic")
    geom, _ = make_geometry(s)
    stretch0, yaw0 = stretch_yaw(np.zeros(3), geom)
    # Independent of the message: the stance's stretch and yaw from the limb functions.
    room_s = geom.s_hor_max - float(np.max(stretch0))
    room_y = min(
        float(np.min(yaw0)) - geom.joint_lower[0], geom.joint_upper[0] - float(np.max(yaw0))
    )
    for key, room in (("stretch_margin", room_s), ("yaw_margin", room_y)):
        check_margins(with_overrides(s, controller={key: 0.999 * room}), geom)
        with pytest.raises(
            ScenarioError, match=f"controller.{key}: must be in \\[0, {room:.4f}\\)"
        ):
            check_margins(with_overrides(s, controller={key: room}), geom)


def test_reference_stride_up_to_the_longest_feasible_stride_is_accepted():
    s = with_overrides(load_scenario("paper_kinematic"), run={"duration": 1.0})
    geom, _ = make_geometry(s)
    from welch_sim.runner import reference_stride_length

    region, _ = reference_stride_length(s, geom)
    longest = min(float(region.s_l_max_grid.max()), s.controller.mpc.upsilon_max[0])
    assert prepare(with_overrides(s, controller={"reference_stride_m": longest})).task
    with pytest.raises(Exception, match="reference_stride_m: must be in"):
        prepare(with_overrides(s, controller={"reference_stride_m": longest * 1.01}))


def test_physics_params_resolve_beside_the_scenario_like_the_reference(tmp_path, monkeypatch):
    folder = tmp_path / "exp"
    folder.mkdir()
    text = (REPO / "models/welch/params.toml").read_text()
    (folder / "robot.toml").write_text(text.replace("l2 = 0.15", "l2 = 0.16"))
    (folder / "s.toml").write_text(KIN + '[physics]\nparams = "robot.toml"\n')
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    geom, params = make_geometry(load_scenario(str(folder / "s.toml")))
    assert params.geometry.l2 == 0.16 and Path(params.source) == folder / "robot.toml"


VACUUM_FIT = '[run]\nduration = 1.0\n[physics]\nsensing = "realistic"\nodometry_fit = "vacuum"\n'


@pytest.mark.parametrize("cups", ["", 'cup_model = "ideal"\n'])
def test_the_vacuum_fit_with_ideal_cups_exits_2(tmp_path, capsys, cups):
    """The model's cups are ideal (params.toml); the scenario leaves them or says so."""
    err = _refused(tmp_path, capsys, VACUUM_FIT + cups)
    assert 'physics.odometry_fit: "vacuum" needs cup model "vacuum"' in err
    assert 'the run\'s is "ideal"' in err
    # where the run's cup model comes from: the scenario's key, or the params file by name
    params = REPO / "models" / "welch" / "params.toml"
    where = "(physics.cup_model)" if cups else f"([cup] model of {params})"
    assert where in err


def test_the_vacuum_fit_refusal_names_the_params_file_the_cups_come_from(tmp_path, capsys):
    (tmp_path / "robot.toml").write_text((REPO / "models/welch/params.toml").read_text())
    err = _refused(tmp_path, capsys, VACUUM_FIT + 'params = "robot.toml"\n')
    assert f'the run\'s is "ideal" ([cup] model of {tmp_path / "robot.toml"})' in err


def test_the_vacuum_fit_is_taken_with_vacuum_cups_from_the_scenario_or_the_params(tmp_path):
    text = (REPO / "models/welch/params.toml").read_text()
    assert text.count('model = "ideal"') == 1
    (tmp_path / "robot.toml").write_text(text.replace('model = "ideal"', 'model = "vacuum"'))
    cases = {
        "scenario.toml": VACUUM_FIT + 'cup_model = "vacuum"\n',
        "from_params.toml": VACUUM_FIT + 'params = "robot.toml"\n',
        # No odometry (exact sensing, the kinematic model): the fit is not applied.
        "exact.toml": VACUUM_FIT.replace('"realistic"', '"exact"'),
        "kinematic.toml": VACUUM_FIT.replace("[run]\n", '[run]\nmode = "kinematic"\n'),
    }
    for name, scenario in cases.items():
        (tmp_path / name).write_text(scenario)
        make_geometry(load_scenario(str(tmp_path / name)))
    # The params file's vacuum cups, overridden by the scenario's ideal ones: refused.
    (tmp_path / "both.toml").write_text(cases["from_params.toml"] + 'cup_model = "ideal"\n')
    with pytest.raises(ScenarioError, match="physics.odometry_fit"):
        make_geometry(load_scenario(str(tmp_path / "both.toml")))


# ---- CSV references ------------------------------------------------------------------
def test_a_csv_with_a_byte_order_mark_is_read(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbft,x,y\n0,0,0\n1,1,0\n")
    ref = CsvReference.from_file(p)
    np.testing.assert_allclose(ref.pose(0.5)[:2], [0.5, 0.0])


@pytest.mark.parametrize("cell", ["1_0", "0x10", "1e", "--1", "1.0.0"])
def test_a_csv_value_that_is_not_a_plain_number_is_refused(tmp_path, cell):
    p = tmp_path / "r.csv"
    p.write_text(f"t,x,y\n0,0,0\n1,{cell},0\n")
    with pytest.raises(TrajectoryError) as err:
        CsvReference.from_file(p)
    assert str(err.value) == f"{p}: row 3 column 'x' is not a number ({cell!r})"


@pytest.mark.parametrize("cell, value", [("10", 10.0), ("-.5", -0.5), ("+2.", 2.0), ("1E-3", 1e-3)])
def test_plain_decimal_numbers_are_read(tmp_path, cell, value):
    p = tmp_path / "r.csv"
    p.write_text(f"t,x,y\n0,0,0\n1,{cell},0\n")
    assert CsvReference.from_file(p).pose(1.0)[0] == value


def test_a_csv_that_is_not_utf8_is_one_line(tmp_path):
    p = tmp_path / "r.csv"
    p.write_bytes(b"t,x,y\n0,0,0\n1,\xe9,0\n")
    with pytest.raises(TrajectoryError, match="cannot be read \\(not UTF-8 text"):
        CsvReference.from_file(p)


def test_a_csv_longer_than_the_row_limit_is_refused(tmp_path):
    p = tmp_path / "r.csv"
    p.write_text("t,x,y\n" + "".join(f"{k},0,0\n" for k in range(6)))
    assert CsvReference.from_file(p, max_rows=6).t_end == 5.0
    with pytest.raises(TrajectoryError, match="more than 5 data rows; allowed <= 5"):
        CsvReference.from_file(p, max_rows=5)


# ---- MPC fallbacks -------------------------------------------------------------------
@pytest.mark.parametrize("every, flagged", [(1, True), (40, False)])
def test_a_run_that_mostly_falls_back_is_flagged(tmp_path, every, flagged, inject_solver_faults):
    s = with_overrides(load_scenario("paper_kinematic"), run={"duration": 1.0})
    geom, _ = make_geometry(s)
    controller = make_controller(s, geom)
    mpc = controller.policy.mpc
    # every every-th solve raises
    inject_solver_faults(mpc, dict.fromkeys(range(every, 100_000, every), "exception"))
    summary, _ = run_scenario(s, tmp_path / "out", plots=False, controller=controller)
    share = summary["mpc_fallbacks"] / 100
    assert summary["mpc_fallback_share"] == pytest.approx(share)
    assert (share > 0.1) == flagged  # the injected share, against the documented 10 %
    assert summary["mpc_fallbacks_excessive"] is flagged
    reasons = [w for w in unsafe_reasons(summary) if "fell back" in w]
    assert bool(reasons) is flagged


# ---- CSV output precision ------------------------------------------------------------
def test_positions_far_from_the_origin_are_written_to_a_micrometre(tmp_path):
    import csv

    from welch_sim.outputs import write_timeseries
    from welch_sim.runner import run_loop

    r = run_loop(with_overrides(load_scenario("paper_kinematic"), run={"duration": 0.2}))
    near = r.pose.copy()
    r.pose[:, :2] += 1e6  # the same run a thousand kilometres away
    r.pose_ref[:, :2] -= 1e6
    write_timeseries(r, tmp_path / "far.csv")
    with open(tmp_path / "far.csv") as fh:
        rows = list(csv.DictReader(fh))
    x = np.array([float(row["x"]) for row in rows])
    y_ref = np.array([float(row["y_ref"]) for row in rows])
    np.testing.assert_allclose(x - 1e6, near[:, 0], rtol=0, atol=1e-6)
    np.testing.assert_allclose(y_ref, r.pose_ref[:, 1], rtol=0, atol=1e-6)
    # Below 1000 the text is the 9 significant digits it always was.
    r.pose[:] = near
    write_timeseries(r, tmp_path / "near.csv")
    with open(tmp_path / "near.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [row["x"] for row in rows] == [f"{v:.9g}" for v in near[:, 0]]


def test_the_code_cites_only_documents_a_user_has():
    import re

    cited = set()
    for folder in ("controllers", "welch_sim", "benchmarks", "examples"):
        for f in (REPO / folder).rglob("*.py"):
            cited |= {(f, m) for m in re.findall(r"[\w./-]+\.md\b", f.read_text())}
    assert cited
    for f, name in cited:
        assert (REPO / name).is_file(), f"{f.relative_to(REPO)} cites {name}, not in the repository"


# ---- long references -----------------------------------------------------------------
LONG_LINE = (
    '[run]\nmode = "kinematic"\n[initial]\npose = [0.0, 0.0, 0.0]\n'
    '[reference]\ntype = "line"\nstart = [0.0, 0.0]\nvelocity = [0.1, 0.0]\nduration = 200000.0\n'
)


def test_a_reference_too_long_to_record_is_refused_with_exit_2(tmp_path, capsys):
    err = _refused(tmp_path, capsys, LONG_LINE)
    assert "run.duration: 200000 s is 20000000 ticks" in err and "GiB" in err


def test_a_short_run_of_a_long_reference_has_the_periods_of_a_short_one(tmp_path):
    from welch_sim.scenario import scenario_from_dict

    long_s = scenario_from_dict(
        {
            "run": {"mode": "kinematic", "duration": 2.0},
            "initial": {"pose": [0.0, 0.0, 0.0]},
            "reference": {
                "type": "line",
                "start": [0.0, 0.0],
                "velocity": [0.1, 0.0],
                "duration": 2e5,
            },
        }
    )
    short_s = with_overrides(long_s, reference={**long_s.reference, "duration": 20.0})
    long_t, short_t = prepare(long_s).task, prepare(short_s).task
    m = len(long_t.period_times)
    assert m < 10  # cropped: a few periods, not the 2e5 s reference's 117 000
    np.testing.assert_array_equal(long_t.period_times, short_t.period_times[:m])


@pytest.mark.parametrize(
    "argv",
    [
        ["--duration", "1_0"],
        ["--duration", "0x10"],
        ["--initial-pose", "0", "1_0", "0"],
    ],
)
def test_a_flag_value_that_is_not_a_plain_number_is_refused(tmp_path, capsys, argv):
    """float() reads '1_0' as 10; the command line takes plain decimals only (exit 2, one
    line naming the flag, nothing written)."""
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        main(["run", "paper_kinematic", "--out", str(out), *argv])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith(f"welch-sim run: error: argument {argv[0]}: not a decimal number")
    assert not out.exists()
