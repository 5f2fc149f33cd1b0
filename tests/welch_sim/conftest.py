"""Fixtures shared by the simulator-level tests."""

from __future__ import annotations

import types

import numpy as np
import osqp
import pytest

from welch_sim.exceptions import ScenarioError
from welch_sim.metrics import summarize
from welch_sim.scenario import load_scenario
from welch_sim.surfaces import FLOOR, WALL

#: The summary counters a run through a transition between planes keeps at 0 (the
#: success criteria of docs/surfaces.md, "Floor to wall at an inside corner").
TRANSITION_CLEAN = (
    "joint_limit_violations",
    "link_surface_contacts",
    "self_collisions",
    "cup_detachments",
    "cup_both_planes_ticks",
    "command_clamps",
)


class FaultySolver:
    """Wraps the controller's OSQP object and spoils chosen solves.

    ``"max_iter"`` reports the iteration limit with a useless (non-finite) last iterate,
    which nothing can recover; ``"max_iter_recoverable"`` reports it with the solve's
    real iterate, from which the MPC's refinement recovers the exact optimum."""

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
            x[:] = np.nan
        elif fault == "max_iter_recoverable":
            info.status = "max_iter"
            info.status_val = int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED)
        elif fault == "nan":
            info.status_val = int(osqp.SolverStatus.OSQP_SOLVED)
            x[:] = np.nan
        return types.SimpleNamespace(x=x, y=res.y, info=info)


@pytest.fixture
def inject_solver_faults():
    """``inject(mpc, faults)``: spoil the MPC's solves numbered in ``faults`` (1-based call
    count -> "exception" | "infeasible" | "max_iter" | "max_iter_recoverable" | "nan");
    returns the wrapper."""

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


def _transition_run(s, module):
    """Run scenario ``s`` with its plug-in (built by ``module.make``, wrapped while the
    run lasts) and its plant captured: ``(result, summary, plant, controller)``."""
    from welch_sim.runner import default_plant_factory, run_loop

    made, captured = {}, {}
    make = module.make

    def wrapped(**options):
        made["controller"] = c = make(**options)
        return c

    def factory(sc, geom, params):
        captured["plant"] = plant = default_plant_factory(sc, geom, params)
        return plant

    mp = pytest.MonkeyPatch()
    mp.setattr(module, "make", wrapped)
    try:
        res = run_loop(s, plant_factory=factory)
    finally:
        mp.undo()
    return res, summarize(res), captured["plant"], made["controller"]


def _check_clean(summary) -> None:
    """Every counter of :data:`TRANSITION_CLEAN` at 0, and no fall."""
    for key in TRANSITION_CLEAN:
        assert summary[key] == 0, key
    assert not summary["fell"]


def _off_plan(res, transition, first: int = 0) -> int:
    """Cup-ticks (from tick ``first``) at which a cup the plan says holds a plane does not
    hold it (the moving cup, from its release to its settle, is not counted)."""
    code = {"floor": FLOOR, "wall": WALL}
    held = res.surfaces.held[: res.n]
    bad = 0
    for k in range(first, res.n):
        plan = transition.surface_of_cups(res.t[k] - transition.t0)
        bad += sum(p is not None and held[k, j] != code[p] for j, p in enumerate(plan))
    return bad


def _base_pose(plant):
    """The base body's world position (3,) and rotation (3, 3) in ``plant`` now."""
    from welch_sim.model.scene import base_body_id

    b = base_body_id(plant.model)
    return np.array(plant.data.xpos[b]), np.array(plant.data.xmat[b]).reshape(3, 3)


@pytest.fixture(scope="session")
def transition():
    """The transition scenarios' physics-run helpers: ``run(s, module)``,
    ``check_clean(summary)``, ``off_plan(result, transition, first=0)``, ``base(plant)``
    (see :func:`_transition_run`, :func:`_check_clean`, :func:`_off_plan`,
    :func:`_base_pose`)."""
    return types.SimpleNamespace(
        run=_transition_run, check_clean=_check_clean, off_plan=_off_plan, base=_base_pose
    )
