"""Unknown keys and names: one format in every table of a scenario or sweep file,
``<file>: <table.key>: unknown key (did you mean 'x'?); allowed: ...`` and
``<file>: <table.key>: must be one of ..., got 'y' (did you mean 'x'?)``. The expected
"did you mean" is the key a reader sees one typo away; the allowed lists are the
tables' documented keys (README, module docstrings)."""

from __future__ import annotations

import pytest

from welch_sim.cli import main
from welch_sim.exceptions import ScenarioError
from welch_sim.sweep import sweep_from_dict

RUN_KEYS = "mode, scene, duration, seed, video, settle_time, converge_tol, max_fallback_share"
REFERENCE_TYPES = "paper, line, circle, figure_eight, polyline, csv"
KIN = '[run]\nmode = "kinematic"\nduration = 1.0\n'


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            "[run]\nduraton = 3\n",
            f"run.duraton: unknown key (did you mean 'duration'?); allowed: {RUN_KEYS}",
        ),
        (
            KIN + '[reference]\ntype = "polyline"\nwaypoints = [[0, -1], [1, -1]]\nspeeed = 0.1\n',
            "reference.speeed: unknown key for type 'polyline' (did you mean 'speed'?); "
            "allowed: type, waypoints, speed, directed, heading, time_scale",
        ),
        (
            KIN + '[reference]\ntype = "line"\nstart = [0, -1]\nvelocity = [0.1, 0]\n'
            "duration = 1\nspeeed = 0.1\n",  # no key of a line is close to it
            "reference.speeed: unknown key for type 'line'; "
            "allowed: type, start, velocity, duration, heading, time_scale",
        ),
        (
            KIN + '[reference]\ntype = "circel"\n',
            f"reference.type: must be one of {REFERENCE_TYPES}, got 'circel' "
            "(did you mean 'circle'?)",
        ),
        (
            KIN + "[disturbance.push]\nat = 1.0\n",
            "disturbance.push.at: unknown key (did you mean 't'?); allowed: duration, impulse, t",
        ),
        (
            KIN + "[disturbance.pushh]\nt = 1.0\n",
            "disturbance.pushh: unknown key (did you mean 'push'?); allowed: pose_noise, push, "
            "cup_failure, slip_patch, recovery_tol, recovery_hold",
        ),
        (
            KIN + '[gait]\ntype = "wvae"\n',
            "gait.type: must be one of tripod, ripple, wave, custom, got 'wvae' "
            "(did you mean 'wave'?)",
        ),
        (
            KIN + '[[gait.switch]]\nat = 1.0\ntype = "rippel"\n',
            "gait.switch[0].type: must be one of tripod, ripple, wave, got 'rippel' "
            "(did you mean 'ripple'?)",
        ),
        (
            '[run]\nmode = "kineamtic"\n',
            "run.mode: must be one of kinematic, physics, got 'kineamtic' "
            "(did you mean 'kinematic'?)",
        ),
    ],
)
def test_unknown_keys_and_names_read_alike_in_every_table(tmp_path, capsys, text, expected):
    scen = tmp_path / "s.toml"
    scen.write_text(text)
    code = main(["run", str(scen), "--out", str(tmp_path / "out"), "--quiet"])
    assert code == 2
    assert capsys.readouterr().err.strip() == f"welch-sim: {scen}: {expected}"


def test_an_unknown_scene_name_gets_a_did_you_mean(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text('[run]\nscene = "flor"\n')
    assert main(["run", str(scen), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"welch-sim: {scen}: run.scene: must be one of floor, wall")
    assert err.endswith("got 'flor' (did you mean 'floor'?)")


@pytest.mark.parametrize("name", ["incline:200", "incline", "corner:0.1", "ledge:abc"])
def test_a_known_scene_form_out_of_range_gets_no_suggestion_of_itself(name):
    """A known form with a suffix out of its range (or bare ``incline``, which needs
    one) is told the forms and their ranges, not "did you mean" its own form."""
    from welch_sim.inclination import SCENE_FORMS, scene_inclination

    with pytest.raises(ValueError) as exc:
        scene_inclination(name)
    assert str(exc.value) == f"must be one of {SCENE_FORMS}, got {name!r}"
    with pytest.raises(ValueError, match=r"\(did you mean 'incline:DEG'\?\)$"):
        scene_inclination("inclne:30")


@pytest.mark.parametrize(
    "data, expected",
    [
        (
            {"base": "paper_kinematic", "metirc": "x"},
            "metirc: unknown key (did you mean 'metric'?); allowed: name, description, base, "
            "seed, metric, set, grid, random",
        ),
        (
            {"base": "paper_kinematic", "set": {"run.duraton": 2.0}},
            f"run.duraton: unknown key (did you mean 'duration'?); allowed: {RUN_KEYS}",
        ),
        (
            {"base": "paper_kinematic", "random": {"n": 2, "run.seed": {"lo": 0, "high": 3}}},
            "random.run.seed.lo: unknown key (did you mean 'low'?); "
            "allowed: low, high, log, choices",
        ),
    ],
)
def test_a_sweep_files_unknown_keys_read_alike(data, expected):
    with pytest.raises(ScenarioError) as err:
        sweep_from_dict(data, source="sw.toml")
    assert str(err.value) == f"sw.toml: {expected}"
