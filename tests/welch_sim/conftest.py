"""Fixtures shared by the simulator-level tests."""

from __future__ import annotations

import types

import numpy as np
import osqp
import pytest

from welch_sim.exceptions import ScenarioError
from welch_sim.scenario import load_scenario


class FaultySolver:
    """Wraps the controller's OSQP object and spoils chosen solves."""

    def __init__(self, real, faults: dict[int, str]):
        self.real, self.faults, self.calls = real, faults, 0

    def update(self, **kw):
        return self.real.update(**kw)

    def warm_start(self, **kw):
        return self.real.warm_start(**kw)

    def solve(self, **kw):
        self.calls += 1
        fault = self.faults.get(self.calls)
        res = self.real.solve(**kw)
        if fault is None:
            return res
        if fault == "exception":
            raise RuntimeError("injected solver crash")
        info = types.SimpleNamespace(iter=res.info.iter, status=fault, status_val=None)
        x = np.array(res.x, dtype=float)
        if fault == "infeasible":
            info.status_val = int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE)
        elif fault == "max_iter":
            info.status_val = int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED)
        elif fault == "nan":
            info.status_val = int(osqp.SolverStatus.OSQP_SOLVED)
            x[:] = np.nan
        return types.SimpleNamespace(x=x, y=res.y, info=info)


@pytest.fixture
def inject_solver_faults():
    """``inject(mpc, faults)``: spoil the MPC's solves numbered in ``faults`` (1-based call
    count -> "exception" | "infeasible" | "max_iter" | "nan"); returns the wrapper."""

    def inject(mpc, faults: dict[int, str]) -> FaultySolver:
        mpc._solver = FaultySolver(mpc._solver, faults)
        return mpc._solver

    return inject


@pytest.fixture
def scene_refusal(tmp_path):
    """``refusal(name) -> (path, message)``: a scenario file with ``[run] scene = name``
    is refused; the message is one line."""

    def refusal(name: str) -> tuple[str, str]:
        p = tmp_path / "s.toml"
        p.write_text(f'[run]\nmode = "physics"\nscene = "{name}"\n')
        with pytest.raises(ScenarioError) as err:
            load_scenario(str(p))
        msg = str(err.value)
        assert "\n" not in msg
        return str(p), msg

    return refusal
