"""The constrained MPC (Eq. 12-15): optimality, constraints, fallbacks, solver reuse.

Every test runs with each QP solver (``MpcConfig.qp_solver``): the autouse fixture
``qp_solver`` makes every :class:`StrideMpc` built in a test use it. Tests of OSQP's own
machinery (its set-up, the compiled-solver path, its settings) are marked ``OSQP_ONLY``.
"""

import dataclasses

import numpy as np
import osqp
import pytest
from scipy.optimize import minimize

from controllers.exceptions import SolverError
from controllers.frames import wrap_angle
from controllers.geometry import RobotGeometry
from controllers.limb import PeriodLimbKernel, limb_constraints
from controllers.mpc import MpcConfig, MpcResult, StrideMpc
from controllers.qp import QP_SOLVERS
from controllers.stride import error_model, nominal_model

GEOM = RobotGeometry.from_params()
# The paper's bounds exactly (no servo margins), where a test counts active constraints.
PAPER_BOUNDS = MpcConfig(stretch_margin=0.0, yaw_margin=0.0)
FEAS_TOL = 1e-6
WIDE_DELTA = dict(delta_min=(-0.1, -0.5, -0.2), delta_max=(0.1, 0.5, 0.2))


@pytest.fixture(scope="module")
def geom():
    return GEOM


@pytest.fixture(autouse=True, params=QP_SOLVERS)
def qp_solver(request, monkeypatch):
    """Every StrideMpc of the test uses this QP solver (the config's other fields kept)."""
    name = request.param
    if name != "osqp":
        pytest.importorskip(name)
    init = StrideMpc.__init__

    def with_solver(self, geom, config=None):
        init(self, geom, dataclasses.replace(config or MpcConfig(), qp_solver=name))

    monkeypatch.setattr(StrideMpc, "__init__", with_solver)
    return name


# Tests of OSQP itself (its set-up, compiled path and settings) run with OSQP alone.
OSQP_ONLY = pytest.mark.parametrize("qp_solver", ["osqp"], indirect=True)


def qp_object(mpc):
    """The object whose ``solve`` the step calls (OSQP, or the dense solver)."""
    return mpc._solver if mpc.config.qp_solver == "osqp" else mpc._dense


def limb_values(u):
    return limb_constraints(np.asarray(u, dtype=float), GEOM, jacobian=False)


def assert_feasible(mpc, u):
    g = limb_values(u)
    assert np.all(np.isfinite(u))
    assert np.all(g <= mpc.limb_bounds.upper + FEAS_TOL), g - mpc.limb_bounds.upper
    assert np.all(g >= mpc.limb_bounds.lower - FEAS_TOL), g - mpc.limb_bounds.lower


def rollout_prediction(cfg, xi, z_ref, u_ref, gamma, gamma_dot, ups_prev):
    """Stacked prediction of Eq. 12 as ``xi0 + M x``, built by step-by-step rollouts."""
    A, B = error_model(z_ref, u_ref, gamma, gamma_dot)
    G, H = np.eye(3) + cfg.ts * A, cfg.ts * B

    def run(x0, ups, delta):
        out, x, u = [], np.array(x0, dtype=float), np.array(ups, dtype=float)
        for k in range(cfg.n_p):
            if k < cfg.n_c:
                u = u + delta[3 * k : 3 * k + 3]
            x = G @ x + H @ u
            out.append(x)
        return np.concatenate(out)

    n = 3 * cfg.n_c
    xi0 = run(xi, ups_prev, np.zeros(n))
    M = np.stack([run(np.zeros(3), np.zeros(3), np.eye(n)[j]) for j in range(n)], axis=1)
    return xi0, M


def independent_cost(cfg, args):
    """J(x) of Eq. 14 from the rollout, with its gradient."""
    xi0, M = rollout_prediction(cfg, *args)
    w = np.tile(cfg.q_weight, cfg.n_p)
    r = np.tile(cfg.r_weight, cfg.n_c)

    def cost(x):
        e = xi0 + M @ x
        return e @ (w * e) + x @ (r * x), 2 * M.T @ (w * e) + 2 * r * x

    return cost, xi0, M, w, r


# ---- acceptance 2: unconstrained optimum -------------------------------------------------
@pytest.mark.parametrize("limb_on", [True, False])
def test_unconstrained_solution_equals_closed_form(limb_on):
    cfg = MpcConfig(limb_constraints=limb_on)
    mpc = StrideMpc(GEOM, cfg)
    args = (
        np.array([0.012, -0.02, 0.01]),
        np.array([0.4, 0.1, 0.3]),
        np.array([0.12, 0.2, 0.05]),
        0.3,
        0.9,
        np.array([0.004, -0.01, 0.002]),
    )
    _, xi0, M, w, r = independent_cost(cfg, args)
    # min ||W^1/2 (xi0 + M x)||^2 + ||R^1/2 x||^2 as one linear least-squares problem.
    lhs = np.vstack([np.sqrt(w)[:, None] * M, np.diag(np.sqrt(r))])
    rhs = np.concatenate([-np.sqrt(w) * xi0, np.zeros(M.shape[1])])
    x_star = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
    # The test is only meaningful if no bound is near: check that independently.
    assert np.all(np.abs(x_star) < 0.5 * np.tile(cfg.delta_max, cfg.n_c))
    moves = args[2] + args[5] + np.cumsum(x_star.reshape(cfg.n_c, 3), axis=0)
    assert np.all(limb_values(moves) < mpc.limb_bounds.upper - 0.01)

    res = mpc.step(*args)
    assert res.status == "solved" and not res.fallback
    assert np.max(np.abs(res.delta_horizon.ravel() - x_star)) <= 1e-6
    assert np.allclose(res.u, args[2] + args[5] + x_star[:3], atol=1e-6)
    assert not res.active.any()
    # No limb row active: the first QP's solution is the answer (module docstring).
    assert res.sqp_iters == 1 and (res.converged or not limb_on)


def test_qp_cost_matches_independent_cost():
    cfg = MpcConfig()
    mpc = StrideMpc(GEOM, cfg)
    args = (np.array([0.3, -0.1, 0.2]), np.array([1.0, 2.0, -0.4]), np.array([0.2, -0.3, 0.2]),
            0.6, 1.2, np.array([0.01, 0.02, -0.03]))  # fmt: skip
    cost, *_ = independent_cost(cfg, args)
    p, q, const = mpc.qp_cost(*args)
    for x in np.random.default_rng(0).normal(size=(5, 6)) * 0.05:
        j, grad = cost(x)
        assert 0.5 * x @ p @ x + q @ x + const == pytest.approx(j, rel=1e-12, abs=1e-12)
        assert np.allclose(p @ x + q, grad, rtol=1e-10, atol=1e-10)


# ---- acceptance 3: active stretch constraint ----------------------------------------------
def slsqp_stride(mpc, args, n_moves):
    """The stride of the MPC's nonlinear problem for ``args`` solved by SLSQP on the
    independently built cost: the bounds on Delta upsilon and upsilon and the limb
    constraints (of :mod:`controllers.limb`) on the first ``n_moves`` moves."""
    cfg = mpc.config
    ups_prev = args[5]
    base = args[2] + ups_prev
    hi_t = np.tile(mpc.limb_bounds.upper, n_moves)
    lo_t = np.tile(mpc.limb_bounds.lower, n_moves)

    def moves_of(x):
        return base + np.cumsum(np.reshape(x, (cfg.n_c, 3)), axis=0)[:n_moves]

    def upsilon_slack(x):
        ups = ups_prev + np.cumsum(np.reshape(x, (cfg.n_c, 3)), axis=0)
        return np.concatenate([(ups - cfg.upsilon_min).ravel(), (cfg.upsilon_max - ups).ravel()])

    cost, *_ = independent_cost(cfg, args)
    j0 = cost(np.zeros(3 * cfg.n_c))[0]  # subtracted: SLSQP's ftol is absolute
    sol = minimize(
        lambda x: cost(x)[0] - j0,
        np.zeros(3 * cfg.n_c),
        jac=lambda x: cost(x)[1],
        method="SLSQP",
        bounds=list(
            zip(np.tile(cfg.delta_min, cfg.n_c), np.tile(cfg.delta_max, cfg.n_c), strict=True)
        ),
        constraints=[
            {"type": "ineq", "fun": lambda x: hi_t - limb_values(moves_of(x)).ravel()},
            {"type": "ineq", "fun": lambda x: limb_values(moves_of(x)).ravel() - lo_t},
            {"type": "ineq", "fun": upsilon_slack},
        ],
        options={"ftol": 1e-12, "maxiter": 500},
    )
    assert sol.success
    return base + sol.x[:3]


STRETCH_CASES = {
    "one_leg": (np.array([0.2, 0.6, 0.1]), np.array([-0.5, -0.3, 0.0])),
    # Straight ahead: legs 1 and 4 reach the stretch limit together (nearly parallel rows).
    "two_legs": (np.array([0.2, 0.0, 0.0]), np.array([-0.5, 0.0, 0.0])),
}


@pytest.mark.parametrize("case", sorted(STRETCH_CASES))
@pytest.mark.parametrize("all_moves", [False, True])
def test_stretch_violating_optimum_is_projected_on_the_boundary(all_moves, case):
    cfg = MpcConfig(limb_all_moves=all_moves, **WIDE_DELTA)
    n_moves = cfg.n_c if all_moves else 1
    u_ref, xi = STRETCH_CASES[case]
    args = (xi, np.array([0.0, 0.0, 0.3]), u_ref, 0.2, 1.0, np.zeros(3))
    mpc = StrideMpc(GEOM, cfg)
    hi, lo = mpc.limb_bounds.upper, mpc.limb_bounds.lower
    base = u_ref + args[5]

    def moves_of(delta_horizon):
        return base + np.cumsum(np.reshape(delta_horizon, (cfg.n_c, 3)), axis=0)[:n_moves]

    free = StrideMpc(GEOM, dataclasses.replace(cfg, limb_constraints=False)).step(*args)
    g_free = limb_values(moves_of(free.delta_horizon))
    violated = g_free > hi + 1e-3
    assert violated.any() and not violated[:, 6:].any()  # stretch rows only

    res = mpc.step(*args)
    assert res.status == "solved" and not res.fallback
    assert_feasible(mpc, res.u)
    g = limb_values(moves_of(res.delta_horizon))
    assert np.all(g <= hi + FEAS_TOL) and np.all(g >= lo - FEAS_TOL)
    assert np.min(np.abs(g[violated] - np.broadcast_to(hi, g.shape)[violated])) <= 1e-6
    if not all_moves:  # the paper's formulation: the applied stride is on the boundary
        assert np.max(np.abs(limb_values(res.u)[violated[0]] - hi[violated[0]])) <= 1e-6
        assert np.all(res.active[violated[0]])

    # Same nonlinear problem solved by SLSQP on the independently built cost.
    assert np.max(np.abs(res.u - slsqp_stride(mpc, args, n_moves))) <= 1e-5


# ---- acceptance 4: forced failures ----------------------------------------------------------
def test_infeasible_bounds_fall_back_to_feasible_hold():
    cfg = MpcConfig(upsilon_max=(0.05, 0.5, 0.5))
    mpc = StrideMpc(GEOM, cfg)
    ups_prev = np.array([0.15, 0.0, 0.0])  # 0.1 above the bound, Delta limited to 0.02
    args = (np.zeros(3), np.zeros(3), np.array([0.05, 0.0, 0.0]), 0.5, 1.0, ups_prev)
    res = mpc.step(*args)
    assert res.status == "fallback_infeasible" and res.fallback
    assert_feasible(mpc, res.u)
    assert np.allclose(res.u, args[2] + ups_prev)  # Delta upsilon = 0 was feasible
    assert np.allclose(res.delta, 0.0)


def test_infeasible_bounds_with_infeasible_hold_shrink_towards_reference():
    cfg = MpcConfig(upsilon_max=(0.01, 0.5, 0.5))
    mpc = StrideMpc(GEOM, cfg)
    u_ref = np.array([0.2, 0.0, 0.0])
    ups_prev = np.array([0.1, 0.0, 0.0])  # hold = 0.3 m: beyond the stretch limit
    assert np.any(limb_values(u_ref + ups_prev) > mpc.limb_bounds.upper)
    res = mpc.step(np.zeros(3), np.zeros(3), u_ref, 0.5, 1.0, ups_prev)
    assert res.status == "fallback_infeasible"
    assert_feasible(mpc, res.u)
    # On the segment u_ref -> hold, near the boundary (bisection resolution 16^-4).
    s = (res.u[0] - u_ref[0]) / ups_prev[0]
    assert 0.0 < s < 1.0 and np.allclose(res.u[1:], 0.0)
    assert np.max(limb_values(res.u) - mpc.limb_bounds.upper) > -1e-3


MAX_ITER_ARGS = (np.array([-0.2, 0.1, 0.05]), np.zeros(3), np.array([0.2, 0.3, 0.1]), 0.2, 1.0,
                 np.zeros(3))  # fmt: skip


@OSQP_ONLY
def test_max_iter_one_falls_back_without_the_refinement():
    cfg = MpcConfig(osqp_max_iter=1, refine_active_set=False, qp_hot_start=False)
    mpc = StrideMpc(GEOM, cfg)
    res = mpc.step(*MAX_ITER_ARGS)
    assert res.status == "fallback_max_iter" and res.fallback
    assert_feasible(mpc, res.u)
    assert np.allclose(res.u, MAX_ITER_ARGS[2])
    assert mpc.qp_recoveries == 0


@OSQP_ONLY
def test_a_qp_at_the_iteration_limit_is_solved_from_its_last_iterate(monkeypatch):
    """OSQP stopped after one ADMM iteration at every QP of the step: the refinement
    from each iterate's active set gives the QP's exact optimum, so the step's stride is
    the one the same nonlinear problem has when solved independently (SLSQP on the
    independently built cost), and the one OSQP's own converged solves give. With a
    single refinement round (no working-set correction) it cannot get there from the
    rough iterate, whose active set lacks the binding limb row, and the step falls back
    as before."""
    import controllers.mpc as mpc_module

    cfg = MpcConfig(qp_hot_start=False)
    converged = StrideMpc(GEOM, cfg).step(*MAX_ITER_ARGS)
    assert converged.status == "solved" and converged.qp_iters > 1
    cut = dataclasses.replace(cfg, osqp_max_iter=1)
    mpc = StrideMpc(GEOM, cut)
    res = mpc.step(*MAX_ITER_ARGS)
    assert res.status == "solved" and not res.fallback
    assert 1 <= res.qp_iters <= res.sqp_iters  # at most one ADMM iteration per QP
    assert mpc.qp_recoveries >= 1
    assert np.max(np.abs(res.u - converged.u)) <= 1e-12
    assert_feasible(mpc, res.u)
    # a constrained optimum (a row binds: the stride is not the unconstrained one)
    assert np.max(np.abs(res.delta_horizon.ravel() - mpc._x_unc)) > 1e-4
    assert np.max(np.abs(res.u - slsqp_stride(mpc, MAX_ITER_ARGS, cfg.n_c))) <= 1e-5

    monkeypatch.setattr(mpc_module, "_RECOVERY_ROUNDS", 1)
    mpc = StrideMpc(GEOM, cut)
    res = mpc.step(*MAX_ITER_ARGS)
    assert res.status == "fallback_max_iter" and res.fallback
    assert mpc.qp_recoveries == 0


@pytest.mark.parametrize("where", ["xi", "z_ref", "gamma", "upsilon_prev", "u_ref"])
def test_nan_input_returns_finite_feasible_stride(where):
    mpc = StrideMpc(GEOM)
    args = dict(xi=np.array([0.1, 0.0, 0.0]), z_ref=np.zeros(3), u_ref=np.array([0.2, 0.3, 0.1]),
                gamma=0.5, gamma_dot=1.0, upsilon_prev=np.array([0.01, 0.0, 0.0]))  # fmt: skip
    if where == "gamma":
        args[where] = np.nan
    else:
        args[where] = args[where].copy()
        args[where][1] = np.nan
    res = mpc.step(**args)
    assert res.status == "fallback_nonfinite" and res.fallback
    assert_feasible(mpc, res.u)
    assert np.all(np.isfinite(res.upsilon)) and np.all(np.isfinite(res.delta))
    if where in ("xi", "z_ref", "gamma"):
        assert np.allclose(res.u, args["u_ref"] + args["upsilon_prev"])


def test_exception_inside_is_reported_not_raised(monkeypatch):
    mpc = StrideMpc(GEOM)

    def boom(*a, **k):
        raise RuntimeError("solver exploded")

    monkeypatch.setattr(qp_object(mpc), "solve", boom)
    res = mpc.step(np.zeros(3), np.zeros(3), np.array([0.2, 0.0, 0.0]), 0.5, 1.0, np.zeros(3))
    assert res.status == "fallback_exception" and res.fallback
    assert_feasible(mpc, res.u)


def test_infeasible_reference_shrinks_whole_stride():
    """Fallback step 3: u_ref itself violates the limbs; u is shrunk towards 0."""
    mpc = StrideMpc(GEOM)
    u_ref = np.array([0.5, 0.0, 0.0])
    res = mpc.step(np.array([np.nan, 0, 0]), np.zeros(3), u_ref, 0.5, 1.0, np.zeros(3))
    assert res.status == "fallback_nonfinite"
    assert_feasible(mpc, res.u)
    assert 0.0 < res.u[0] < 0.5 and np.max(limb_values(res.u) - mpc.limb_bounds.upper) > -1e-3


# ---- acceptance 5: one OSQP setup --------------------------------------------------------
@OSQP_ONLY
def test_osqp_set_up_once_over_100_steps(monkeypatch):
    calls = []
    original = osqp.OSQP.setup

    def counting(self, *a, **k):
        calls.append(self)
        return original(self, *a, **k)

    monkeypatch.setattr(osqp.OSQP, "setup", counting)
    mpc = StrideMpc(GEOM)
    at_start = len(calls)  # the controller's solver and the start-up check's two
    results = closed_loop(mpc, 100)
    assert len(calls) == at_start  # none while stepping
    assert [s for s in calls if s is mpc._solver] == [mpc._solver]
    assert all(r.status == "solved" for r in results)
    assert sum(r.active.any() for r in results) > 0  # constraints were exercised


# ---- closed-loop properties ---------------------------------------------------------------
def closed_loop(mpc, n_steps, z0=(0.0, -0.6, 0.3), period=1.0):
    """Straight reference along x at 0.2 m per period, body integrated with Eq. 3."""
    u_ref = np.array([0.2, 0.0, 0.0])
    z = np.array(z0, dtype=float)
    ups = np.zeros(3)
    per = int(round(period / mpc.config.ts))
    out = []
    for k in range(n_steps):
        i, s = divmod(k, per)
        if s == 0:
            ups = np.zeros(3)
        gamma, gamma_dot = s / per, 1.0 / period
        z_ref = np.array([0.2 * (i + gamma), 0.0, 0.0])
        xi = z - z_ref
        xi[2] = wrap_angle(xi[2])
        res = mpc.step(xi, z_ref, u_ref, gamma, gamma_dot, ups)
        assert np.allclose(res.upsilon, ups + res.delta) and np.allclose(res.u, u_ref + res.upsilon)
        ups = res.upsilon
        z = z + mpc.config.ts * nominal_model(z, res.u, gamma, gamma_dot)
        out.append(res)
    return out


@OSQP_ONLY
def test_lean_osqp_calls_give_the_wrappers_results():
    """The compiled-solver path of the controller's OSQP equals the public wrapper's."""
    lean, public = StrideMpc(GEOM), StrideMpc(GEOM)
    assert lean._solver._lean is not None  # the fast path is really in use
    public._solver._lean = None  # osqp.OSQP.update / solve
    a, b = closed_loop(lean, 150), closed_loop(public, 150)
    assert sum(r.active.any() for r in a) > 0
    for ra, rb in zip(a, b, strict=True):
        assert ra.status == rb.status and ra.sqp_iters == rb.sqp_iters
        assert ra.qp_iters == rb.qp_iters
        assert np.array_equal(ra.u, rb.u)


def _setup_then(monkeypatch, change):
    """Make every ``osqp.OSQP.setup`` apply ``change(solver)`` after the real one."""
    original = osqp.OSQP.setup

    def patched(self, *a, **k):
        original(self, *a, **k)
        change(self)

    monkeypatch.setattr(osqp.OSQP, "setup", patched)


@OSQP_ONLY
def test_a_missing_compiled_solver_fails_at_construction(monkeypatch):
    """Without osqp's private ``OSQP._solver`` the controller refuses to start (it would
    otherwise fall back at every step)."""
    _setup_then(monkeypatch, lambda s: delattr(s, "_solver"))
    with pytest.raises(SolverError, match=r"_LeanOSQP .*OSQP\._solver is missing"):
        StrideMpc(GEOM)


class _WithoutVecUpdate:
    """A compiled solver that lost ``update_data_vec`` (everything else forwarded)."""

    def __init__(self, inner):
        self._inner = inner

    def __getattr__(self, name):
        if name == "update_data_vec":
            raise AttributeError(name)
        return getattr(self._inner, name)


class _RenamedKeywords(_WithoutVecUpdate):
    """A compiled solver whose ``update_data_vec`` takes other keyword names."""

    def __getattr__(self, name):
        if name == "update_data_vec":
            return lambda q_new=None, l_new=None, u_new=None: None
        return getattr(self._inner, name)


@OSQP_ONLY
def test_a_missing_compiled_call_fails_at_construction(monkeypatch):
    _setup_then(monkeypatch, lambda s: setattr(s, "_solver", _WithoutVecUpdate(s._solver)))
    with pytest.raises(SolverError, match=r"OSQP\._solver\.update_data_vec is missing"):
        StrideMpc(GEOM)


@OSQP_ONLY
def test_a_changed_compiled_signature_fails_at_construction(monkeypatch):
    _setup_then(monkeypatch, lambda s: setattr(s, "_solver", _RenamedKeywords(s._solver)))
    with pytest.raises(SolverError, match="compiled-solver calls fail.*TypeError"):
        StrideMpc(GEOM)


@OSQP_ONLY
def test_a_compiled_path_that_disagrees_with_the_wrapper_fails_at_construction(monkeypatch):
    """The start-up check compares results: a compiled path that drops q (the wrapper's
    update does not) is caught although every call exists and succeeds."""
    import controllers.mpc as mpc_module

    original = mpc_module._compiled_update

    def without_q(ext, q=None, **kwargs):
        original(ext, **kwargs)

    monkeypatch.setattr(mpc_module, "_compiled_update", without_q)
    with pytest.raises(SolverError, match="where the public solve gives"):
        StrideMpc(GEOM)


@OSQP_ONLY
def test_the_start_up_check_leaves_the_controllers_solver_as_set_up(monkeypatch):
    """The check solves on copies: a controller built without it steps identically."""
    import controllers.mpc as mpc_module

    checked = closed_loop(StrideMpc(GEOM), 150)
    monkeypatch.setattr(mpc_module, "_check_compiled", lambda solver, *a: solver._solver)
    unchecked = closed_loop(StrideMpc(GEOM), 150)
    for ra, rb in zip(checked, unchecked, strict=True):
        assert ra.status == rb.status and ra.qp_iters == rb.qp_iters
        assert np.array_equal(ra.u, rb.u)


class _NoRelaxation(StrideMpc):
    """The controller without the relaxation-first QP (always linearise at x^0)."""

    def step(self, *args, **kwargs):
        self._relax_next = False
        return super().step(*args, **kwargs)


def test_relaxation_first_gives_the_sqp_solution():
    """Steps that start from the relaxation (no limb rows) end where the SQP does."""
    fast, full = StrideMpc(GEOM, PAPER_BOUNDS), _NoRelaxation(GEOM, PAPER_BOUNDS)
    linearised = {"fast": 0, "full": 0}
    for name, mpc in (("fast", fast), ("full", full)):
        inner = mpc._linearise

        def counted(*a, name=name, inner=inner):
            linearised[name] += 1
            return inner(*a)

        mpc._linearise = counted
    a, b = closed_loop(fast, 300), closed_loop(full, 300)
    for ra, rb in zip(a, b, strict=True):
        assert ra.status == rb.status == "solved"
        assert np.max(np.abs(ra.u - rb.u)) <= 1e-9
    assert sum(r.active.any() for r in a) > 0  # the limb constraints were exercised
    assert linearised["fast"] < linearised["full"] - 30  # and the relaxation was used


def _relaxed_optimum(mpc, args, ups_prev):
    """The QP of Eq. 14 with the upsilon and Delta upsilon rows only, solved tightly by a
    separate OSQP set-up (the limb rows left out)."""
    import scipy.sparse as sp

    c = mpc.config
    P, q, _ = mpc.qp_cost(*args)
    n = 3 * c.n_c
    A = np.vstack([np.kron(np.tril(np.ones((c.n_c, c.n_c))), np.eye(3)), np.eye(n)])
    lo = np.r_[
        np.tile(c.upsilon_min, c.n_c) - np.tile(ups_prev, c.n_c), np.tile(c.delta_min, c.n_c)
    ]
    hi = np.r_[
        np.tile(c.upsilon_max, c.n_c) - np.tile(ups_prev, c.n_c), np.tile(c.delta_max, c.n_c)
    ]
    solver = osqp.OSQP()
    solver.setup(P=sp.csc_matrix(np.triu(P)), q=q, A=sp.csc_matrix(A), l=lo, u=hi,
                 eps_abs=1e-12, eps_rel=1e-12, max_iter=200000, verbose=False)  # fmt: skip
    return solver.solve(raise_error=False).x


def test_steps_with_no_active_limb_row_return_the_relaxed_optimum():
    """Where the relaxation's optimum meets the limb constraints it is the answer, to
    within the active-set refinement's accuracy (not OSQP's 1e-4)."""
    mpc = StrideMpc(GEOM)
    u_ref, z, ups = np.array([0.3, 0.2, 0.3]), np.array([0.1, 0.5, -0.8]), np.zeros(3)
    compared = 0
    for k in range(60):
        gamma, gamma_dot = (k % 100) / 100, 1.0
        z_ref = np.array([u_ref[0] * gamma, 0.0, 0.0])
        xi = z - z_ref
        xi[2] = wrap_angle(xi[2])
        args = (xi, z_ref, u_ref, gamma, gamma_dot, ups)
        res = mpc.step(*args)
        x = _relaxed_optimum(mpc, args, ups)
        u_star = u_ref + ups + x[:3]
        moves = u_ref + ups + np.cumsum(x.reshape(-1, 3), axis=0)
        g = limb_values(moves)
        inside = (g <= mpc.limb_bounds.upper - 1e-6) & (g >= mpc.limb_bounds.lower + 1e-6)
        if res.status == "solved" and inside.all():
            assert np.max(np.abs(res.u - u_star)) <= 1e-7, k
            compared += 1
        ups = res.upsilon
        z = z + mpc.config.ts * nominal_model(z, res.u, gamma, gamma_dot)
    assert compared > 20


def test_closed_loop_strides_always_feasible_and_finite():
    mpc = StrideMpc(GEOM)
    results = closed_loop(mpc, 300)
    for r in results:
        assert isinstance(r, MpcResult)
        assert_feasible(mpc, r.u)
        assert r.sqp_iters >= 1 and r.solve_ms > 0
        assert r.active.shape == (12,) and r.active.dtype == bool
        lo = np.asarray(mpc.config.delta_min) - 1e-9
        assert np.all(r.delta >= lo) and np.all(r.delta <= np.asarray(mpc.config.delta_max) + 1e-9)
    assert sum(r.active[:6].any() for r in results) > 10


def test_limb_constraints_off_lets_stride_exceed_the_stretch_limit():
    mpc = StrideMpc(GEOM, MpcConfig(limb_constraints=False))
    results = closed_loop(mpc, 150)
    assert all(r.status == "solved" and not r.active.any() for r in results)
    hi = StrideMpc(GEOM).limb_bounds.upper
    assert max(np.max(limb_values(r.u)[:6] - hi[:6]) for r in results) > 1e-3


def test_reset_forgets_warm_start():
    mpc = StrideMpc(GEOM)
    closed_loop(mpc, 20)
    mpc.reset()
    fresh = StrideMpc(GEOM)
    args = (np.array([-0.1, 0.05, 0.0]), np.zeros(3), np.array([0.2, 0.1, 0.0]), 0.3, 1.0,
            np.zeros(3))  # fmt: skip
    assert np.allclose(mpc.step(*args).u, fresh.step(*args).u, atol=1e-7)


# ---- pieces -------------------------------------------------------------------------------
def test_limb_kernel_equals_limb_module():
    kernel = StrideMpc(GEOM)._limb
    assert isinstance(kernel, PeriodLimbKernel)
    u = np.random.default_rng(11).uniform([-0.35, -3.0, -0.9], [0.35, 3.0, 0.9], size=(200, 3))
    g_ref, j_ref = limb_constraints(u, GEOM)
    g, jac = kernel.with_jacobian(u)
    assert np.allclose(g[:, :6], g_ref[:, :6], atol=1e-13)
    assert np.allclose(wrap_angle(g[:, 6:] - g_ref[:, 6:]), 0.0, atol=1e-13)
    assert np.allclose(jac, j_ref, atol=1e-11)
    assert np.allclose(kernel.values(u[0]), g[0], atol=0)


def test_controller_uses_limb_module_when_kernel_disagrees(monkeypatch):
    monkeypatch.setattr("controllers.mpc._matches_limb_module", lambda *a, **k: False)
    mpc = StrideMpc(GEOM)
    assert not isinstance(mpc._limb, PeriodLimbKernel)
    for r in closed_loop(mpc, 30):
        assert r.status == "solved"
        assert_feasible(mpc, r.u)


def test_line_search_reaches_the_boundary():
    mpc = StrideMpc(GEOM)
    u_from, u_to = np.array([0.1, 0.2, 0.0]), np.array([0.4, 0.2, 0.0])
    u, alpha = mpc._largest_feasible(u_from, u_to)
    assert 0.0 < alpha < 1.0
    assert_feasible(mpc, u)
    beyond = u_from + (alpha + 16.0**-4) * (u_to - u_from)
    assert np.any(limb_values(beyond) > mpc.limb_bounds.upper + FEAS_TOL)


@pytest.mark.parametrize(
    ("field", "value"),
    [("n_p", 0), ("n_c", 0), ("n_c", 31), ("ts", 0.0), ("ts", -1.0), ("q_weight", (1.0, 0.0, 1.0)),
     ("r_weight", (-1.0, 1.0, 1.0)), ("upsilon_min", (0.1, 0.0, 0.0)), ("delta_max", (-0.1, 0, 0)),
     ("sqp_max_iter", 0), ("sqp_tol", 0.0), ("osqp_max_iter", 0), ("stretch_margin", -0.1),
     ("n_p", 2.5), ("osqp_adaptive_rho_interval", 0), ("osqp_adaptive_rho_interval", 2.0),
     ("osqp_adaptive_rho_interval", True)],
)  # fmt: skip
def test_config_validation_names_the_field(field, value):
    with pytest.raises(SolverError, match=field) as err:
        MpcConfig(**{field: value})
    assert "allowed" in str(err.value) and "\n" not in str(err.value)


@OSQP_ONLY
def test_adaptive_rho_interval_reaches_osqp():
    for interval in (25, 7):
        mpc = StrideMpc(GEOM, MpcConfig(osqp_adaptive_rho_interval=interval))
        assert mpc._solver.settings.adaptive_rho_interval == interval
        assert mpc._solver.settings.adaptive_rho


def test_margin_excluding_zero_stride_is_rejected():
    with pytest.raises(SolverError, match="stretch_margin"):
        StrideMpc(GEOM, MpcConfig(stretch_margin=0.2))


def test_zero_r_weight_is_accepted():
    mpc = StrideMpc(GEOM, MpcConfig(r_weight=(0.0, 0.0, 0.0)))
    res = mpc.step(np.array([0.01, 0.0, 0.0]), np.zeros(3), np.array([0.1, 0.0, 0.0]), 0.5, 1.0,
                   np.zeros(3))  # fmt: skip
    assert np.all(np.isfinite(res.u))
    assert_feasible(mpc, res.u)


def test_failure_inside_the_fallback_does_not_escape(monkeypatch):
    mpc = StrideMpc(GEOM)

    def boom(*a, **k):
        raise RuntimeError("broken")

    monkeypatch.setattr(qp_object(mpc), "solve", boom)
    if mpc._solver is not None:
        monkeypatch.setattr(mpc._solver, "warm_start", boom)
    monkeypatch.setattr(mpc._limb, "values", boom)
    res = mpc.step(np.zeros(3), np.zeros(3), np.array([0.2, 0.0, 0.0]), 0.5, 1.0, np.zeros(3))
    assert res.fallback and res.status.startswith("fallback_")
    assert np.allclose(res.u, 0.0)  # the zero stride: every foot at its nominal position
    assert_feasible(mpc, res.u)


# ---- the QP solvers ----------------------------------------------------------------------
_INIT = StrideMpc.__init__  # before the fixture replaces it: builds with the config as given


def _built_with(config):
    mpc = StrideMpc.__new__(StrideMpc)
    _INIT(mpc, GEOM, config)
    return mpc


def test_every_solver_gives_osqps_strides_in_closed_loop(qp_solver):
    """The dense solvers and OSQP (each followed by the exact active-set refinement) give
    the same strides on a closed loop with the limb constraints active."""
    if qp_solver == "osqp":
        pytest.skip("the reference itself")
    ours = closed_loop(_built_with(dataclasses.replace(PAPER_BOUNDS, qp_solver=qp_solver)), 300)
    ref = closed_loop(_built_with(PAPER_BOUNDS), 300)
    assert sum(r.active.any() for r in ref) > 10  # limb rows were active
    for ra, rb in zip(ours, ref, strict=True):
        assert ra.status == rb.status == "solved"
        assert np.max(np.abs(ra.u - rb.u)) <= 1e-9


@OSQP_ONLY
@pytest.mark.parametrize("name", ["daqp", "quadprog"])
def test_a_missing_solver_package_is_one_line_naming_the_setting(monkeypatch, name):
    import builtins

    real_import = builtins.__import__

    def no_package(module, *args, **kwargs):
        if module == name:
            raise ImportError(f"No module named {name!r}")
        return real_import(module, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_package)
    with pytest.raises(SolverError) as err:
        _built_with(MpcConfig(qp_solver=name))
    text = str(err.value)
    assert f"qp_solver = {name!r}" in text and "welch-sim[solvers]" in text
    assert "allowed: 'osqp'" in text and "\n" not in text


@OSQP_ONLY
def test_an_unknown_solver_is_refused_with_the_allowed_names():
    with pytest.raises(SolverError) as err:
        MpcConfig(qp_solver="cvxopt")
    assert str(err.value).endswith("qp_solver = 'cvxopt': allowed: 'osqp', 'daqp', 'quadprog'")


# ---- the hot start (MpcConfig.qp_hot_start) -----------------------------------------------
def _counting_solves(mpc):
    """Count the solver's solves of ``mpc`` (OSQP or the dense solver)."""
    solver = qp_object(mpc)
    solve = solver.solve
    count = [0]

    def counted(*a, **k):
        count[0] += 1
        return solve(*a, **k)

    solver.solve = counted
    return count


def test_hot_start_gives_the_strides_of_the_solver_on_every_step(qp_solver):
    """Starting a step's first QP from the last step's active set changes no stride: the
    refinement returns only the QP's unique optimum, whichever set it started from."""
    cold = StrideMpc(GEOM, dataclasses.replace(PAPER_BOUNDS, qp_hot_start=False))
    hot = StrideMpc(GEOM, dataclasses.replace(PAPER_BOUNDS, qp_hot_start=True))
    n_cold, n_hot = _counting_solves(cold), _counting_solves(hot)
    a, b = closed_loop(cold, 300), closed_loop(hot, 300)
    assert sum(r.active.any() for r in a) > 10  # limb rows were active
    for ra, rb in zip(a, b, strict=True):
        assert ra.status == rb.status == "solved"
        assert ra.sqp_iters == rb.sqp_iters
        assert np.max(np.abs(ra.u - rb.u)) <= 1e-12
    assert n_cold[0] >= 300  # every step's first QP went to the solver
    assert n_hot[0] < n_cold[0] / 3  # most steps did without it


@OSQP_ONLY
def test_osqp_gets_the_steps_cost_when_called_after_a_hot_start(monkeypatch):
    """A hot-started step whose later SQP iteration needs OSQP hands it this step's P and
    q first (OSQP still holds an earlier step's otherwise)."""
    mpc = StrideMpc(GEOM, dataclasses.replace(PAPER_BOUNDS, qp_hot_start=True))
    solver = mpc._solver
    log = []  # per step, in order: "hot" (the hot guess was optimal), q given to an
    # update (True / False), "solve"
    update, solve, kkt, step = solver.update, solver.solve, mpc._kkt, mpc.step
    monkeypatch.setattr(solver, "update", lambda **k: (log[-1].append("q" in k), update(**k)))
    monkeypatch.setattr(solver, "solve", lambda **k: (log[-1].append("solve"), solve(**k))[1])

    def kkt_failing_before_later_solves(low, up, **kw):
        # As it is: the hot guess (the step's first call) and the refinement of a solve;
        # failed: a later SQP iteration's try from the previous QP's set, so that the
        # solver is called then.
        if not log[-1]:
            x, work = kkt(low, up, **kw)
            log[-1].append("hot" if x is not None else "cold")
            return x, work
        return kkt(low, up, **kw) if log[-1][-1] == "solve" else (None, None)

    def logged(*a, **k):
        log.append([])
        return step(*a, **k)

    monkeypatch.setattr(mpc, "_kkt", kkt_failing_before_later_solves)
    monkeypatch.setattr(mpc, "step", logged)
    closed_loop(mpc, 300)
    hot_then_solver = [e for e in log if e[:1] == ["hot"] and "solve" in e]
    assert len(hot_then_solver) > 5  # the path was taken
    for entries in log:
        if "solve" in entries:
            assert entries[entries.index("solve") - 1] is True  # the update had q


@OSQP_ONLY
def test_osqp_starts_from_the_last_exact_solution_after_hot_started_steps(monkeypatch):
    """When the steps before did without OSQP, its own last solution is stale: it is
    started from the last step's exact solution (primal x; multipliers of the right
    signs on that QP's active rows) instead."""
    import controllers.mpc as mpc_module

    # Two refinement rounds from the hot guess (one working-set correction): more steps
    # go on to OSQP after hot-started ones (the path under test; the number of rounds
    # does not enter it).
    monkeypatch.setattr(mpc_module, "_HOT_START_ROUNDS", 2)
    mpc = StrideMpc(GEOM, dataclasses.replace(PAPER_BOUNDS, qp_hot_start=True))
    solver = mpc._solver
    log = []  # per step: ("warm", x, y) and "solve" in order
    warm_start, solve, step = solver.warm_start, solver.solve, mpc.step

    def warmed(x=None, y=None):
        log[-1].append(("warm", None if x is None else np.array(x), np.array(y)))
        return warm_start(x=x, y=y)

    monkeypatch.setattr(solver, "warm_start", warmed)
    monkeypatch.setattr(solver, "solve", lambda **k: (log[-1].append("solve"), solve(**k))[1])
    results = []

    def logged(*a, **k):
        log.append([])
        results.append(step(*a, **k))
        return results[-1]

    monkeypatch.setattr(mpc, "step", logged)
    closed_loop(mpc, 300)
    checked = 0
    for k in range(1, len(log)):
        if "solve" not in log[k] or "solve" in log[k - 1] or not results[k - 1].converged:
            continue
        first = log[k].index("solve")
        warm = [e for e in log[k][:first] if e != "solve" and e[0] == "warm"]
        assert warm, k  # the stale start was replaced
        _, x, y = warm[-1]
        assert np.array_equal(x, results[k - 1].delta_horizon.ravel())
        assert y.shape == (mpc._m,) and np.all(np.isfinite(y))
        checked += 1
    assert checked > 3  # the case occurred
