"""OSQP's warm start without subnormal duals, on the paper's run (its first 8 s, kinematic).

The multipliers of rows that are not active (above all the relaxation's unbounded limb
rows) decay over consecutive warm-started solves towards the subnormal floats; the MPC
sets those below ``controllers.mpc._DUAL_FLUSH`` to exactly 0 before the next solve.
Checked here against the same run with the flush off: without it subnormal duals do
occur, with it none reaches a warm start, and the strides are the same bit for bit.
The run has OSQP solve every step's first QP (``qp_hot_start = false``): with the hot
start OSQP sees a few QPs of a run only, too few for the duals to decay that far.
"""

from __future__ import annotations

import numpy as np

import controllers.mpc as mpc_module
from welch_sim.runner import run_loop
from welch_sim.scenario import load_scenario, with_overrides

SUBNORMAL = np.finfo(float).smallest_normal  # 2.2e-308


def _run(monkeypatch, flush):
    """The run's strides, the duals OSQP returned and those given back as warm starts."""
    monkeypatch.setattr(mpc_module, "_DUAL_FLUSH", flush)
    returned, warm = [], []
    solve, warm_start = mpc_module._LeanOSQP.solve, mpc_module._LeanOSQP.warm_start

    def solved(self, raise_error=False):
        res = solve(self, raise_error=raise_error)
        returned.append(np.array(res.y))
        return res

    def warmed(self, x=None, y=None):
        if y is not None:
            warm.append(np.array(y))
        return warm_start(self, x=x, y=y)

    monkeypatch.setattr(mpc_module._LeanOSQP, "solve", solved)
    monkeypatch.setattr(mpc_module._LeanOSQP, "warm_start", warmed)
    s = with_overrides(
        load_scenario("paper_kinematic"),
        run={"duration": 8.0},
        controller={"qp_hot_start": False},  # OSQP takes every step's first QP
    )
    r = run_loop(s)
    monkeypatch.undo()
    return r.u, returned, warm


def _subnormal(y):
    return bool(((y != 0) & (np.abs(y) < SUBNORMAL)).any())


def test_flushed_duals_leave_the_strides_unchanged_and_no_subnormal_warm_start(monkeypatch):
    u_off, returned_off, _ = _run(monkeypatch, 0.0)
    u_on, returned_on, warm_on = _run(monkeypatch, mpc_module._DUAL_FLUSH)
    assert sum(_subnormal(y) for y in returned_off) > 0  # the cause is really there
    assert len(warm_on) > 1  # flushes happened (besides the reset's zeros)
    assert not any(_subnormal(y) for y in warm_on)
    assert not any(_subnormal(y) for y in returned_on)
    assert np.array_equal(u_on, u_off)
