"""Plug-in controllers loaded by the CLI from files outside the package.

Expectations come from what the test's own policies send (a constant stride walks the
body by Eq. 1-2 exactly in the kinematic model; a joint policy's targets appear in the
``_cmd`` columns), not from the runner's output.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from welch_sim.cli import main

REPO = Path(__file__).resolve().parents[2]

CONSTANT_STRIDE = """
class Constant:
    def __init__(self, s_l, psi, s_z):
        self.u = [s_l, psi, s_z]
        self.seen = []

    def reset(self, observation, task):
        self.task = task

    def act(self, observation):
        for key in ("pose", "reference", "key_point", "joints", "cups"):
            observation[key]  # the mapping of the environments' observations
        assert len(observation["joints"]) == 24 and len(observation["cups"]) == 6
        return self.u


def make(s_l=0.1, psi=0.0, s_z=0.0):
    return Constant(s_l, psi, s_z)
"""


def _scenario(folder: Path, body: str, name="plug") -> Path:
    p = folder / f"{name}.toml"
    p.write_text(f'name = "{name}"\n' + body)
    return p


def _rows(path: Path) -> list[dict]:
    with open(path) as fh:
        return list(csv.DictReader(fh))


def test_a_stride_plugin_beside_the_scenario_walks_its_strides(tmp_path):
    """A constant stride (0.1 m straight ahead) from a file beside the scenario: the CLI
    writes the usual outputs, every row's stride is the policy's, and at every period
    boundary the body has advanced 0.1 m per period (Eq. 1-2 with S_z = 0)."""
    (tmp_path / "const.py").write_text(CONSTANT_STRIDE)
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "kinematic"\nduration = 6.0\n[reference]\ntype = "paper"\n'
        "[initial]\npose = [0.0, -1.0, 0.0]\n"
        '[controller]\npolicy = "const:make"\n[controller.options]\ns_l = 0.1\n',
    )
    out = tmp_path / "out"
    code = main(["run", str(sc), "--out", str(out), "--quiet"])
    assert code == 0
    for f in ("timeseries.csv", "periods.csv", "summary.json", "trajectory.png"):
        assert (out / f).is_file(), f
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"] == "stride policy const:make"
    assert summary["qp_solver"] is None and summary["qp_hot_start"] is None  # no MPC ran
    assert summary["mpc_qp_recoveries"] is None
    assert summary["joint_limit_violations"] == 0 and summary["policy_error"] is None
    rows = _rows(out / "timeseries.csv")
    assert len(rows) == 600
    assert {(r["S_l"], r["Psi"], r["S_z"]) for r in rows} == {("0.1", "0", "0")}
    periods = _rows(out / "periods.csv")
    starts = {round(float(p["t_start"]), 6): i for i, p in enumerate(periods)}
    checked = 0
    for r in rows:
        t = round(float(r["t"]), 6)
        if t in starts:
            assert float(r["x"]) == pytest.approx(0.1 * starts[t], abs=1e-9)
            assert float(r["y"]) == pytest.approx(-1.0, abs=1e-12)
            checked += 1
    assert checked >= 5


def test_a_joint_plugin_from_a_path_sends_its_targets_in_physics(tmp_path):
    """The shipped example joint policy (home posture, cups on) copied outside the
    package and given by path: its targets are the commanded joints of every row, the
    cups stay on, and the robot stands within a centimetre of its start."""
    shutil.copy(REPO / "examples" / "joint_policy.py", tmp_path / "stand.py")
    out = tmp_path / "out"
    code = main(
        [
            "run",
            "paper",
            "--policy",
            f"{tmp_path / 'stand.py'}:make",
            "--level",
            "joint",
            "--duration",
            "2",
            "--no-video",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert code == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["controller"].startswith("joint policy") and summary["fell"] is False
    rows = _rows(out / "timeseries.csv")
    assert len(rows) == 200
    cmd = np.array(
        [[float(r[f"leg{j}_q{k}_cmd"]) for j in range(1, 7) for k in range(1, 5)] for r in rows]
    )
    assert np.all(cmd == 0.0)
    assert {r[f"leg{j}_suction"] for r in rows for j in range(1, 7)} == {"1"}
    start = np.array([float(rows[0]["x"]), float(rows[0]["y"])])
    end = np.array([float(rows[-1]["x"]), float(rows[-1]["y"])])
    assert np.linalg.norm(end - start) < 0.01
    assert math.isnan(float(rows[0]["S_l"]))  # a joint policy gives no stride


def test_the_example_stride_policy_walks_to_the_reference(tmp_path):
    """examples/stride_policy.py as the README runs it (here 5 s, kinematic): its first
    act reads ``gamma``, a (1,) array of the observation mapping, and the run goes on;
    it points the body at the key points, so the 2.5 m start offset of ``paper`` shrinks
    to under half."""
    out = tmp_path / "out"
    policy = f"{REPO / 'examples' / 'stride_policy.py'}:make"
    flags = ["--mode", "kinematic", "--duration", "5", "--no-plots", "--quiet"]
    assert main(["run", "paper", "--policy", policy, "--out", str(out), *flags]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["policy_error"] is None and summary["joint_limit_violations"] == 0
    assert summary["final_position_error_m"] < 0.5 * summary["max_position_error_m"]
    assert summary["max_position_error_m"] == pytest.approx(2.5, abs=0.01)


BAD_POLICIES = [
    ("missing_module:make", None, "cannot import 'missing_module'"),
    ("pol:nothing", "def make():\n    return lambda o: [0.1, 0, 0]\n", "no callable 'nothing'"),
    ("pol:make", "import not_a_module\n", "importing"),
    ("pol:make", "def make():\n    raise RuntimeError('no licence')\n", "factory raised"),
    ("pol:make", "def make():\n    return 42\n", "no act(observation)"),
    ("pol:make", "def make():\n    return lambda o: 1 / 0\n", "ZeroDivisionError"),
    ("pol:make", "def make():\n    return lambda o: [0.1, 0.0]\n", "3 numbers"),
    ("pol:make", "def make():\n    return lambda o: [float('nan'), 0, 0]\n", "non-finite"),
    ("pol:make", "def make():\n    return lambda o: 'fast'\n", "3 numbers"),
]


@pytest.mark.parametrize("spec, source, fragment", BAD_POLICIES)
def test_a_bad_plugin_is_bad_input_in_one_line(tmp_path, capsys, spec, source, fragment):
    if source is not None:
        (tmp_path / "pol.py").write_text(source)
    sc = _scenario(
        tmp_path,
        f'[run]\nmode = "kinematic"\nduration = 1.0\n[controller]\npolicy = "{spec}"\n',
    )
    out = tmp_path / "out"
    code = main(["run", str(sc), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1, err
    assert spec in err and fragment in err, err
    assert not out.exists()  # nothing written
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]


@pytest.mark.parametrize(
    "spec, places",
    [
        ("sub/nope.py:make", ["scenario's folder", "working directory"]),
        ("nosuchmod:make", ["nosuchmod.py", "scenario's folder", "working directory", "sys.path"]),
    ],
)
def test_a_policy_not_found_names_every_place_searched(tmp_path, capsys, monkeypatch, spec, places):
    scen_dir, work = tmp_path / "scen", tmp_path / "work"
    scen_dir.mkdir()
    work.mkdir()
    monkeypatch.chdir(work)
    sc = _scenario(
        scen_dir, f'[run]\nmode = "kinematic"\nduration = 1.0\n[controller]\npolicy = "{spec}"\n'
    )
    code = main(["run", str(sc), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err, err
    assert str(scen_dir) in err and str(work) in err, err
    for place in places:
        assert place in err, err


@pytest.mark.parametrize(
    "source, fragment",
    [
        (
            "def make():\n    return lambda o: {'q': [0.0] * 24, 'suction': [1.0] * 5}\n",
            "suction",
        ),
        (
            "def make():\n    return lambda o: {'q': [float('inf')] * 24, 'suction': [1] * 6}\n",
            "non-finite",
        ),
        ("def make():\n    return lambda o: [0.0] * 30\n", "expected an Action"),
        (
            "def make():\n    return lambda o: {'q': [0.0] * 24, 'suction': [1] * 6,"
            " 'diagnostics': [1]}\n",
            "diagnostics must be a mapping",
        ),
        (
            "def make():\n    return lambda o: {'q': [0.0] * 24, 'suction': [1] * 6,"
            " 'diagnostics': {'u': [1.0, 2.0]}}\n",
            "diagnostics['u']",
        ),
    ],
)
def test_a_bad_joint_action_is_bad_input(tmp_path, capsys, source, fragment):
    (tmp_path / "pol.py").write_text(source)
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "physics"\nduration = 0.5\nvideo = false\n'
        '[controller]\npolicy = "pol:make"\nlevel = "joint"\n',
    )
    code = main(["run", str(sc), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "out").exists()


def test_a_joint_policy_is_refused_in_kinematic_mode(tmp_path, capsys):
    shutil.copy(REPO / "examples" / "joint_policy.py", tmp_path / "stand.py")
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "kinematic"\nduration = 1.0\n'
        '[controller]\npolicy = "stand:make"\nlevel = "joint"\n',
    )
    code = main(["run", str(sc), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "controller.level" in err and "physics" in err


def test_a_policy_failing_later_stops_the_run_with_the_rows_so_far(tmp_path, capsys):
    (tmp_path / "late.py").write_text(
        "def make():\n"
        "    def act(o):\n"
        "        if o['t'] >= 1.0:\n"
        "            raise ValueError('sensor lost')\n"
        "        return [0.1, 0.0, 0.0]\n"
        "    return act\n"
    )
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "kinematic"\nduration = 3.0\n[controller]\npolicy = "late:make"\n',
    )
    out = tmp_path / "out"
    code = main(["run", str(sc), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert code == 3 and "policy failed" in err and "sensor lost" in err
    summary = json.loads((out / "summary.json").read_text())
    assert "sensor lost" in summary["policy_error"]
    rows = _rows(out / "timeseries.csv")
    assert len(rows) == 100  # t = 0.00 .. 0.99 s
    assert all(np.isfinite(float(r["leg1_q1_cmd"])) for r in rows)


def test_a_plugin_that_leaves_the_ranges_is_reported_unsafe(tmp_path, capsys):
    """The testbed's checks hold for a plug-in: a stride far beyond the limb constraints
    drives joints out of range in the kinematic model (which does not clamp), and the run
    says so with exit 3 and the counts."""
    (tmp_path / "const.py").write_text(CONSTANT_STRIDE)
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "kinematic"\nduration = 2.0\n'
        '[controller]\npolicy = "const:make"\n[controller.options]\ns_l = 0.35\n',
    )
    out = tmp_path / "out"
    code = main(["run", str(sc), "--out", str(out), "--quiet"])
    assert code == 3
    summary = json.loads((out / "summary.json").read_text())
    rows = _rows(out / "timeseries.csv")
    q = np.array(
        [[float(r[f"leg{j}_q{k}"]) for j in range(1, 7) for k in range(1, 5)] for r in rows]
    )
    from controllers.geometry import RobotGeometry

    geom = RobotGeometry.from_params()
    lo, hi = geom.q_lower.ravel(), geom.q_upper.ravel()
    outside = int(np.count_nonzero((q < lo - 1e-3) | (q > hi + 1e-3)))
    assert outside > 0
    assert summary["joint_limit_violations"] == outside  # one sample per tick here
    assert summary["command_clamps"] > 0


def test_a_bad_model_table_is_reported_before_any_output(tmp_path, capsys):
    """A negative link mass in the robot's parameter file (a model table, checked on the
    model side) is bad input of a physics run: one line, exit 2, nothing written."""
    text = (REPO / "models" / "welch" / "params.toml").read_text()
    assert "\nbody = 3.0\n" in text
    (tmp_path / "bad.toml").write_text(text.replace("\nbody = 3.0\n", "\nbody = -3.0\n"))
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "physics"\nduration = 1.0\nvideo = false\n'
        f'[physics]\nparams = "{tmp_path / "bad.toml"}"\n',
    )
    code = main(["run", str(sc), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "mass.body" in err, err
    assert not [p for p in tmp_path.iterdir() if "out" in p.name]


def test_a_plugin_module_may_define_dataclasses(tmp_path, capsys):
    """A plug-in file is a real module while it loads (dataclasses look it up)."""
    (tmp_path / "dc.py").write_text(
        "from __future__ import annotations\n"
        "import dataclasses\n\n"
        "@dataclasses.dataclass\n"
        "class Straight:\n"
        "    s_l: float = 0.1\n\n"
        "    def act(self, observation):\n"
        "        return [self.s_l, 0.0, 0.0]\n\n"
        "def make():\n"
        "    return Straight()\n"
    )
    sc = _scenario(
        tmp_path, '[run]\nmode = "kinematic"\nduration = 0.5\n[controller]\npolicy = "dc:make"\n'
    )
    assert main(["run", str(sc), "--out", str(tmp_path / "out"), "--quiet"]) == 0, (
        capsys.readouterr().err
    )


def test_what_a_policy_does_to_its_observation_never_reaches_the_record(tmp_path):
    """A policy that overwrites the arrays it is handed (where it may) records the same
    rows as one that does not; the reference rows it cannot write at all."""
    from welch_sim.runner import run_loop
    from welch_sim.scenario import load_scenario, with_overrides

    (tmp_path / "rude.py").write_text(
        "import numpy as np\n"
        "def make(rude=True):\n"
        "    def act(o):\n"
        "        if rude:\n"
        "            o.pose[:] = 0.0\n"
        "            o['pose'][:] = 0.0\n"
        "            try:\n"
        "                o.reference[:] = 0.0\n"
        "            except ValueError:\n"
        "                pass\n"
        "        return [0.1, 0.0, 0.0]\n"
        "    return act\n"
    )
    base = with_overrides(load_scenario("paper_kinematic"), run={"duration": 1.0})
    runs = []
    for rude in (True, False):
        s = with_overrides(
            base,
            controller={"policy": f"{tmp_path / 'rude.py'}:make", "options": {"rude": rude}},
        )
        runs.append(run_loop(s))
    a, b = runs
    assert np.array_equal(a.pose, b.pose) and np.array_equal(a.pose_ref, b.pose_ref)
    assert a.pose[0, 1] == -1.0  # the start pose, not the zeros the policy wrote


CONFIG_DUMP = """
import json


def make(controller_config, dump):
    with open(dump, "w") as fh:
        json.dump(
            {
                "stretch_margin": controller_config.mpc.stretch_margin,
                "lift_height": controller_config.gait.lift_height,
            },
            fh,
        )
    return lambda o: [0.1, 0.0, 0.0]
"""


def test_a_factory_declaring_controller_config_gets_the_scenarios_tables(tmp_path):
    """A factory with a ``controller_config`` parameter receives the scenario's
    [controller] and [gait] values (set here to values no default has)."""
    (tmp_path / "cfg.py").write_text(CONFIG_DUMP)
    dump = tmp_path / "seen.json"
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "kinematic"\nduration = 0.5\n'
        f'[controller]\npolicy = "cfg:make"\nstretch_margin = 0.0071\n'
        f'[controller.options]\ndump = "{dump}"\n[gait]\nlift_height = 0.0233\n',
    )
    assert main(["run", str(sc), "--out", str(tmp_path / "out"), "--quiet"]) == 0
    assert json.loads(dump.read_text()) == {"stretch_margin": 0.0071, "lift_height": 0.0233}


def test_controller_config_is_not_an_option(tmp_path, capsys):
    (tmp_path / "cfg.py").write_text(CONFIG_DUMP)
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "kinematic"\nduration = 0.5\n[controller]\npolicy = "cfg:make"\n'
        '[controller.options]\ncontroller_config = 1\ndump = "x.json"\n',
    )
    out = tmp_path / "out"
    assert main(["run", str(sc), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "controller_config" in err and "cfg:make" in err, err
    assert not out.exists()


def test_the_corner_climb_runs_the_paper_controller_with_the_scenarios_settings():
    """floor_to_wall's plug-in walks and climbs with the paper's controller: the scenario's
    [controller] and [gait] reach it (they used to be dropped)."""
    from controllers.corner_climb import CornerClimb
    from welch_sim.runner import make_controller, make_geometry
    from welch_sim.scenario import load_scenario, with_overrides

    s = with_overrides(
        load_scenario("floor_to_wall"),
        controller={"stretch_margin": 0.0042},
        gait={"lift_height": 0.021},
    )
    geom, params = make_geometry(s)
    climb = make_controller(s, geom, params=params).policy
    assert isinstance(climb, CornerClimb)
    assert climb.config.mpc.stretch_margin == 0.0042
    assert climb.config.gait.lift_height == 0.021


@pytest.mark.parametrize(
    "policy, options, fragment",
    [
        ("controllers.convex_transition:make", 'follow = "false"', "follow = 'false'"),
        ("controllers.corner_descent:make", "hold = -1.0", "hold = -1.0"),
        ("controllers.corner_descent:make", "hold = nan", "hold = nan"),
    ],
)
def test_the_transition_plugins_refuse_bad_options(tmp_path, capsys, policy, options, fragment):
    sc = _scenario(
        tmp_path,
        '[run]\nmode = "physics"\nduration = 0.1\n'
        f'[controller]\npolicy = "{policy}"\nlevel = "joint"\n[controller.options]\n{options}\n',
    )
    out = tmp_path / "out"
    assert main(["run", str(sc), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err and policy in err, err
    assert not out.exists()


def _wall_plugin(folder: Path, example: str, level: str, feedforward: bool, name: str) -> Path:
    """A 0.4 s physics run on the wall of the shipped example ``example`` (copied beside
    the scenario) at ``level``, with or without ``controller.stance_feedforward``."""
    shutil.copy(REPO / "examples" / f"{example}.py", folder / f"{example}.py")
    return _scenario(
        folder,
        '[run]\nmode = "physics"\nscene = "wall"\nduration = 0.4\nvideo = false\n'
        '[reference]\ntype = "paper"\n[initial]\npose = [0.0, -1.0, 0.0]\n'
        f'[controller]\npolicy = "{example}:make"\nlevel = "{level}"\n'
        f"stance_feedforward = {str(feedforward).lower()}\n",
        name=name,
    )


def _commands(rows: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """(joint targets (n, 6, 4), suction commands (n, 6)) of a timeseries."""
    q = [[[float(r[f"leg{j}_q{k}_cmd"]) for k in range(1, 5)] for j in range(1, 7)] for r in rows]
    cups = [[float(r[f"leg{j}_suction"]) for j in range(1, 7)] for r in rows]
    return np.array(q), np.array(cups)


def test_a_stride_plugin_gets_the_stance_feedforward(tmp_path):
    """controller.stance_feedforward with a stride-level plug-in leads the stance targets
    of the testbed's gait, as for the paper's controller. Both runs see the same first
    observation, so the policy asks for the same stride and the gait computes the same
    targets: on the first tick only the legs commanded to hold differ, by the lead.
    Every tick with three or more cups held is led (no detachment in 0.4 s), none is
    skipped; without the option the counts are null."""
    flags = ["--no-plots", "--quiet"]
    runs = {}
    for ff in (True, False):
        sc = _wall_plugin(tmp_path, "stride_policy", "stride", ff, f"ff_{ff}")
        out = tmp_path / f"out_{ff}"
        assert main(["run", str(sc), "--out", str(out), *flags]) == 0
        runs[ff] = (json.loads((out / "summary.json").read_text()), _rows(out / "timeseries.csv"))
    on, off = runs[True][0], runs[False][0]
    assert on["controller"] == off["controller"] == "stride policy stride_policy:make"
    assert on["stance_feedforward"] is True and off["stance_feedforward"] is False
    assert on["cup_detachments"] == 0
    q_on, cups_on = _commands(runs[True][1])
    q_off, cups_off = _commands(runs[False][1])
    assert np.array_equal(cups_on[0], cups_off[0])
    held = cups_on[0] > 0.5
    assert 3 <= held.sum() < 6  # a tripod: some legs hold, the others swing
    lead = np.abs(q_on[0] - q_off[0]).max(axis=1)  # per leg [rad]
    assert np.all(lead[~held] == 0.0)  # a swing leg's target is the gait's own
    assert np.all(lead[held] > 1e-4)  # every holding leg's target leads
    stance_rows = (cups_on > 0.5).sum(axis=1) >= 3
    assert on["stance_feedforward_ticks"] == int(stance_rows.sum()) > 0
    assert on["stance_feedforward_skipped"] == 0
    assert off["stance_feedforward_ticks"] is None and off["stance_feedforward_skipped"] is None


def test_a_joint_plugin_refuses_the_stance_feedforward(tmp_path, capsys):
    """A joint-level policy sends its own targets: the feedforward, which leads the
    gait's, is bad input there (one line naming the file and the key, nothing written)."""
    sc = _wall_plugin(tmp_path, "joint_policy", "joint", True, "joint_ff")
    out = tmp_path / "out"
    code = main(["run", str(sc), "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1, err
    assert str(sc) in err and "controller.stance_feedforward" in err, err
    assert "own targets" in err, err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]
    # the same file with the option off runs
    sc.write_text(sc.read_text().replace("stance_feedforward = true", "stance_feedforward = false"))
    assert main(["run", str(sc), "--out", str(out), "--no-plots", "--quiet"]) == 0
