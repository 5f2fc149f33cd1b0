"""benchmarks/wall_payload_torques.py's helpers (the scenario it runs, the held cups'
tilt) and benchmarks/stance_compliance.py's use of them."""

import importlib.util
import warnings
from pathlib import Path

import numpy as np
import pytest

_BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(name, _BENCH / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


bench = _load("wall_payload_torques")


def test_the_largest_held_tilt_skips_the_cups_not_held():
    nan = np.nan
    tilt = np.array([[nan, 3.0, nan, nan, nan, nan], [nan, nan, 7.5, nan, nan, 1.0]])
    assert bench.max_held_tilt(tilt) == 7.5
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nanmax of all-NaN would warn and give NaN
        assert bench.max_held_tilt(np.full((4, 6), nan)) is None
        assert bench.max_held_tilt(np.zeros((0, 6))) is None  # no tick ran


def test_scenario_with_sets_the_payload_duration_and_keys():
    s = bench.scenario_with("wall_climb", 2.5, 1.5, ["physics.stance_stiffness=[0.5,0.5,0.5,1.0]"])
    assert s.physics.payload_kg == 2.5 and s.run.duration == 1.5
    assert s.physics.stance_stiffness == (0.5, 0.5, 0.5, 1.0)
    with pytest.raises(SystemExit, match="--set 'physics'"):
        bench.scenario_with("wall_climb", 0.0, 1.0, ["physics"])
    compliance = _load("stance_compliance")  # the same helper, imported under its name
    s = compliance.scenario_with("wall_climb", 7.5, 0.5, [])
    assert s.physics.payload_kg == 7.5 and s.run.duration == 0.5
