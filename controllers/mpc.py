"""Constrained predictive tracking of the stride (Sec. 3.2, Eq. 12-15): OSQP inside SQP.

Problem solved at every control step k. Decision variable: the increments
``x = Delta upsilon~ = [Delta upsilon_k; ...; Delta upsilon_{k+N_c-1}]`` (3 N_c values).

    min  J = xi~^T Q~ xi~ + x^T R~ x                      (Eq. 14, Q~ = I (x) Q, R~ = I (x) R)
    s.t. xi~ = G~ xi_k + h~ upsilon_{k-1} + H~ x           (Eq. 13, :mod:`controllers.condensed`)
         upsilon_min <= I~ x + 1~ upsilon_{k-1} <= upsilon_max
         delta_min   <= x                      <= delta_max
         lower <= g(u_n) <= upper,  u_n = u_r + upsilon_{k-1} + sum_{i<=n} Delta upsilon_i
                                                            (Eq. 15, g = the 12 limb functions)

As a QP in x: ``J = 1/2 x^T P x + q^T x + const`` with ``P = 2 (H~^T Q~ H~ + R~)`` and
``q = 2 H~^T Q~ (G~ xi_k + h~ upsilon_{k-1})``. The applied stride is
``u = u_r + upsilon_{k-1} + Delta upsilon*_k``.

Decisions where the paper is silent (defaults of :class:`MpcConfig`):

* Limb constraints on every move of the control horizon (n = 1..N_c), not only on the
  first one (``limb_all_moves=True``). The second move is held for the rest of the
  prediction horizon, so constraining it keeps the prediction physically meaningful;
  it costs nothing extra (one vectorised evaluation of the 12 functions for all moves).
* Bounds on the stride correction ``upsilon = u - u_r``: +-(0.20 m, pi/2 rad, pi/6 rad).
  0.20 m is the size of the reference stride itself (S_l never has to go negative), a
  direction correction beyond 90 degrees would walk away from the reference, and pi/6
  per stride is more turn than the yaw limits of joint 1 allow at any stride length
  (so the limb constraints, not this bound, decide the turning rate).
* Bounds on the increment per control step (t_s = 0.01 s): +-(0.02 m, 0.10 rad, 0.05 rad).
  A cap on how far the commanded stride may jump between two ticks: at Gamma_B = 1/2 a
  0.02 m change of S_l moves the body target by 1 cm. R = 500 I keeps ordinary
  increments far below the cap; it binds only in the first ticks of a large error.
* SQP: linearise the limb functions at x^0 = the previous solution shifted by one move
  (zero after :meth:`StrideMpc.reset` or a fallback), solve the QP, re-linearise at the
  new iterate, and so on. Converged when the step ``||x^{j+1} - x^j||_inf <= sqp_tol``
  (1e-4) from an iterate x^j whose constrained moves all satisfy the nonlinear limb
  constraints, and x^{j+1} passes that check too; x^{j+1} is returned. Also converged
  after any QP whose exact active set holds no limb row, if x^{j+1} passes the check:
  x^{j+1} then minimises the (convex) cost under the linear rows alone, a relaxation of
  the problem, and is feasible for the problem itself, so it is its solution. That
  ends most steps after one QP (the limb constraints are inactive most of the time).
  When the previous step ended so, the step starts with that relaxation itself (the
  limb rows left out, no linearisation): its optimum, if it meets the nonlinear limb
  constraints, is the solution by the same argument (only when the active-set
  refinement made it exact); if not, the SQP above starts from x^0 as usual. The
  relaxation counts as one of the ``sqp_max_iter`` QPs and is skipped when
  ``sqp_max_iter`` is 1.
  Otherwise the loop stops after ``sqp_max_iter`` QPs. P and q change once per step; between SQP
  iterations only l, u and the limb rows of A change. The convergence is linear with a
  small rate (the QP Hessian leaves out the curvature of the limb functions): the
  second QP's step is typically ~1/30 of the first, so with a limb constraint active
  two QPs per step are the rule and the returned stride is within ~1e-6 of the SQP
  fixed point (the benchmark compares it with SLSQP).
* The first QP of a step is solved by OSQP (``osqp_eps_abs = osqp_eps_rel = 1e-4``,
  warm-started, at most 4000 ADMM iterations: a few QPs in the first seconds of the
  paper runs, with strides at their bounds, need more than 1000) and then refined
  exactly: starting from the active set OSQP reports,
  a few rounds of a primal-dual active-set method on the equality-constrained QP (one
  Schur-complement solve on P^-1 each) give a point that is used only if it is the
  exact QP optimum (every row within 1e-9, multipliers of the right sign). This is the
  idea of OSQP's own "polishing", which stays off because it prints to stdout when no
  constraint is active. The QP of a later SQP iteration is first tried by the same
  refinement from the previous QP's active set; OSQP is called when it fails.
  When OSQP stops at its iteration limit, the refinement is tried from its last
  iterate's active set (``_RECOVERY_ROUNDS`` rounds of it): if it
  ends on the exact optimum (the same test) the step goes on with it, as after a
  solve; only otherwise is the step a ``"fallback_max_iter"``
  (``StrideMpc.qp_recoveries`` counts the QPs so recovered).
  Multipliers OSQP returns below 1e-200 in magnitude are set to exactly 0 before its
  next warm start (``_DUAL_FLUSH``): those of inactive rows, above all the relaxation's
  unbounded limb rows, decay over the warm-started solves into subnormal floats, which
  slow the compiled solver's arithmetic on many CPUs. The strides stay the same bit for
  bit (tests/welch_sim/test_mpc_duals.py).
* Hot start (``qp_hot_start``, on by default): the first QP of a step is first tried
  by that refinement from the previous step's final active set without its limb rows
  (linearised at another point; the refinement adds those that bind), with up to
  ``_HOT_START_ROUNDS`` rounds, and OSQP is called only when the
  refinement does not end on an optimum. Each QP has one optimum
  (P is positive definite) and the refinement returns a point only when it passes the
  optimality test (rows within 1e-9, no multiplier wrong-signed beyond the dual
  tolerance), so a stride changes only (a) by rounding, where two working sets both
  pass the test; (b) where one path's working set holds a limb row of zero multiplier
  and the other's does not, which decides whether the step takes the relaxation's
  optimum (not seen on the shipped runs); or (c) where the refinement fails and
  OSQP's approximate solution is applied, or OSQP reaches its iteration limit and the
  refinement cannot recover the QP from its last iterate: OSQP then starts from
  another point (after steps that did without it, from the last step's exact solution
  and multipliers, :meth:`StrideMpc._warm_from_exact`, its own last solution being
  stale). Measured on the shipped scenarios, on against off: docs/performance.md.
  ``qp_hot_start = false`` has the solver take every step's first QP (the form
  described above).
* ``qp_solver = "daqp"`` or ``"quadprog"`` (:mod:`controllers.qp`, the optional extra
  ``welch-sim[solvers]``) replaces OSQP by an exact dense active-set solver; the
  refinement and everything else stay the same (its multipliers give the active set).
  On the shipped runs the three give the same strides (the refinement's result is the
  exact optimum whichever solver found the active set).
* After the loop the applied stride is checked against the nonlinear limb constraints
  within ``feas_tol`` (1e-6). If it fails (only after ``sqp_max_iter`` QPs without
  convergence), the increment is shrunk along the segment from the last safe stride
  (the latest SQP iterate whose applied stride is feasible, else the fallback stride
  below) towards it, and the largest feasible fraction found by a vectorised bisection
  (resolution 16^-4) is applied; status stays ``"solved"`` (``line_search_alpha < 1``
  says so) unless that fraction is 0 (``"fallback_line_search"``).
* The 12 limb functions and their Jacobian are evaluated by
  :class:`controllers.limb.PeriodLimbKernel` at a period start with every foot at p0,
  which is exactly Eq. 8-11 (the constructor checks it against
  :func:`controllers.limb.limb_constraints` and uses that function when they disagree);
  ``step(..., limb=)`` passes the kernel of where the gait really stands.

Fallback policy (never raises, never returns NaN). Triggered by: non-finite inputs
(``"fallback_nonfinite"``), an OSQP status other than solved / solved_inaccurate
(``"fallback_infeasible"`` for primal or dual infeasibility, ``"fallback_max_iter"``
where the refinement does not recover the QP from OSQP's last iterate,
``"fallback_time_limit"``, ``"fallback_non_convex"``, ``"fallback_osqp_<status>"``), a
non-finite QP solution or linearisation (``"fallback_nonfinite"``), or any exception
inside the step (``"fallback_exception"``). The stride returned is the first of

1. ``u_r + upsilon_{k-1}`` (Delta upsilon = 0) if it satisfies the nonlinear limb
   constraints;
2. if ``u_r`` is feasible: the feasible point closest to ``u_r + upsilon_{k-1}`` found by
   bisection on the segment from ``u_r`` (upsilon shrunk towards 0);
3. otherwise the same bisection on the segment from the zero stride (all feet at their
   nominal positions, which the constructor checks to be feasible) towards ``u_r``.

The fallback honours the limb constraints (safety) but not the bounds on upsilon and
Delta upsilon. Non-finite ``u_r`` / ``upsilon_{k-1}`` are treated as absent: the
reported upsilon (delta) is then 0 where it cannot be computed. With the limb
constraints disabled the fallback is ``u_r + upsilon_{k-1}`` (else ``u_r``, else 0).

``MpcResult.active`` flags the limb constraints within ``active_tol`` of a bound at the
returned stride.

A kernel with ``extra_bounds`` (:class:`controllers.loads_model.StackedKernel`, the load
constraints) has further rows after its limb rows, with those constant bounds; they are
linearised, checked and bisected exactly as the limb rows (the fallback's "feasible"
includes them), and only the limb rows are reported in ``active``.
"""

from __future__ import annotations

import dataclasses
import math
import time
import typing

import numpy as np
import osqp
import scipy.sparse as sp
from scipy.linalg import lapack

from controllers.condensed import CondensedPrediction, NilpotentCost, condense, discretise
from controllers.exceptions import SolverError
from controllers.frames import wrap_angle
from controllers.geometry import RobotGeometry
from controllers.limb import (
    LimbBounds,
    PeriodLimbKernel,
    PeriodState,
    limb_constraints,
    row_bounds,
)
from controllers.qp import QP_SOLVERS, make_dense_solver
from controllers.stride import error_model

_NU = 3  # inputs (S_l, Psi, S_z)
_NG = 12  # limb constraints per move of the tripod (a stretch and a yaw per leg)
_SOLVED = (int(osqp.SolverStatus.OSQP_SOLVED), int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE))
_FAIL_STATUS = {
    int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE): "fallback_infeasible",
    int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE): "fallback_infeasible",
    int(osqp.SolverStatus.OSQP_DUAL_INFEASIBLE): "fallback_infeasible",
    int(osqp.SolverStatus.OSQP_DUAL_INFEASIBLE_INACCURATE): "fallback_infeasible",
    int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED): "fallback_max_iter",
    int(osqp.SolverStatus.OSQP_TIME_LIMIT_REACHED): "fallback_time_limit",
    int(osqp.SolverStatus.OSQP_NON_CVX): "fallback_non_convex",
}
_OSQP_INFTY = 1e30  # OSQP's infinity (the wrapper clips bounds to it the same way)
# Duals below this magnitude are set to exactly 0 before OSQP's next warm start: the
# multipliers of inactive rows (above all the relaxation's unbounded limb rows) decay
# geometrically over the ADMM iterations of consecutive warm-started solves and would
# otherwise reach subnormal floats (below 2.2e-308), on which the arithmetic of the
# compiled solver is slow on many CPUs. 1e-200 is far below any multiplier that matters
# (the dual tolerances are ~1e-8) and far above the subnormal range.
_DUAL_FLUSH = 1e-200
_REFINE_TOL = 1e-9  # [m | rad] row tolerance for accepting the active-set refinement
# Rounds of the KKT refinement: each solves on the working set and either accepts the
# point or drops or adds one row, so N rounds allow N - 1 working-set corrections.
_ACTIVE_SET_ROUNDS = 4
# Rounds from the hot start's guess (the last step's active set): a step whose active
# set changed by more rows than a few still ends on the refinement.
_HOT_START_ROUNDS = 12
# Rounds when recovering a QP at OSQP's iteration limit (rare: the step would otherwise
# be a fallback, so many are allowed; 4 recovered every such QP probed so far).
_RECOVERY_ROUNDS = 24
_MAX_ITER = int(osqp.SolverStatus.OSQP_MAX_ITER_REACHED)
_BISECTION_POINTS = 16  # points per bisection round
_BISECTION_ROUNDS = 4  # resolution 16^-4 of the segment


def _fail(field: str, value, rule: str) -> SolverError:
    return SolverError(f"controllers/mpc.py MpcConfig.{field} = {value!r}: {rule}")


@dataclasses.dataclass(frozen=True)
class MpcConfig:
    """Configuration of :class:`StrideMpc` (defaults: the paper's Sec. 5 values)."""

    ts: float = 0.01  # [s] sampling time t_s
    n_p: int = 30  # [-] prediction horizon N_p
    n_c: int = 2  # [-] control horizon N_c
    q_weight: tuple[float, float, float] = (10.0, 10.0, 10.0)  # diag Q [1/m^2, 1/m^2, 1/rad^2]
    r_weight: tuple[float, float, float] = (500.0, 500.0, 500.0)  # diag R [1/m^2, 1/rad^2 ..]
    upsilon_min: tuple[float, float, float] = (-0.20, -math.pi / 2, -math.pi / 6)  # [m,rad,rad]
    upsilon_max: tuple[float, float, float] = (0.20, math.pi / 2, math.pi / 6)  # [m, rad, rad]
    delta_min: tuple[float, float, float] = (-0.02, -0.10, -0.05)  # [m, rad, rad] per step
    delta_max: tuple[float, float, float] = (0.02, 0.10, 0.05)  # [m, rad, rad] per step
    limb_constraints: bool = True  # enforce Eq. 10-11
    limb_all_moves: bool = True  # on every move of the control horizon (else first only)
    # Margins the paper does not have: the servos' tracking error in physics
    # (docs/decisions.md); 0 gives the paper's bounds exactly.
    stretch_margin: float = 0.002  # [m] keep L_s <= S_hor,max - margin
    yaw_margin: float = 0.02  # [rad] keep q1 a margin inside its range
    feas_tol: float = 1e-6  # [m | rad] final check of the nonlinear limb constraints
    active_tol: float = 1e-5  # [m | rad] distance to a bound reported as active
    sqp_max_iter: int = 5  # [-] QPs per step at most
    sqp_tol: float = 1e-4  # [m | rad] stop when ||x^{j+1} - x^j||_inf <= sqp_tol
    refine_active_set: bool = True  # exact KKT solve on OSQP's active set
    osqp_eps_abs: float = 1e-4  # [-] OSQP absolute tolerance (the KKT refinement is exact)
    osqp_eps_rel: float = 1e-4  # [-] OSQP relative tolerance
    osqp_max_iter: int = 4000  # [-] ADMM iterations per QP
    osqp_check_termination: int = 5  # [-] ADMM iterations between termination checks
    osqp_scaling: int = 10  # [-] Ruiz equilibration iterations
    osqp_rho: float = 0.1  # [-] initial ADMM step size
    osqp_adaptive_rho: bool = True  # [-] adapt rho during the ADMM iterations
    # [ADMM iterations] between two rho adaptations; >= 1 (OSQP's 0 would pick the
    # interval from the measured set-up time, so runs would not repeat bit for bit)
    osqp_adaptive_rho_interval: int = 25
    # The QP solver: "osqp" (ADMM, the default), or the exact dense active-set solvers
    # "daqp" and "quadprog" of controllers/qp.py (the optional extra welch-sim[solvers]).
    qp_solver: str = "osqp"
    # The first QP of a step tried first by the exact active-set solve on the previous
    # step's final active set, the solver called only when that set is not optimal
    # (module docstring); False: the solver takes every step's first QP.
    qp_hot_start: bool = True

    def __post_init__(self):
        def is_int(v):
            return isinstance(v, int | np.integer) and not isinstance(v, bool)

        integers = (
            "n_p",
            "n_c",
            "sqp_max_iter",
            "osqp_max_iter",
            "osqp_check_termination",
            "osqp_adaptive_rho_interval",
        )
        for name in integers:
            v = getattr(self, name)
            if not is_int(v) or v < 1:
                raise _fail(name, v, "allowed: integer >= 1")
        if self.n_c > self.n_p:
            raise _fail("n_c", self.n_c, f"allowed: 1 <= n_c <= n_p = {self.n_p}")
        if self.qp_solver not in QP_SOLVERS:
            allowed = ", ".join(repr(n) for n in QP_SOLVERS)
            raise _fail("qp_solver", self.qp_solver, f"allowed: {allowed}")
        if not is_int(self.osqp_scaling) or self.osqp_scaling < 0:
            raise _fail("osqp_scaling", self.osqp_scaling, "allowed: integer >= 0")
        positive = ("ts", "sqp_tol", "feas_tol", "active_tol", "osqp_eps_abs", "osqp_rho")
        for name in positive:
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise _fail(name, v, "allowed: finite float > 0")
        for name in ("osqp_eps_rel", "stretch_margin", "yaw_margin"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise _fail(name, v, "allowed: finite float >= 0")
        for name, rule in (("q_weight", "> 0"), ("r_weight", ">= 0")):
            v = np.asarray(getattr(self, name), dtype=float)
            ok = v.shape == (3,) and np.all(np.isfinite(v))
            ok = ok and (np.all(v > 0) if rule == "> 0" else np.all(v >= 0))
            if not ok:
                raise _fail(name, getattr(self, name), f"allowed: 3 finite values {rule}")
        for lo_name, hi_name in (("upsilon_min", "upsilon_max"), ("delta_min", "delta_max")):
            lo = np.asarray(getattr(self, lo_name), dtype=float)
            hi = np.asarray(getattr(self, hi_name), dtype=float)
            if lo.shape != (3,) or np.any(np.isnan(lo)) or np.any(lo > 0):
                raise _fail(lo_name, getattr(self, lo_name), "allowed: 3 values in [-inf, 0]")
            if hi.shape != (3,) or np.any(np.isnan(hi)) or np.any(hi < 0):
                raise _fail(hi_name, getattr(self, hi_name), "allowed: 3 values in [0, inf]")


@dataclasses.dataclass(frozen=True)
class MpcResult:
    """Stride of one control step and its diagnostics."""

    u: np.ndarray  # (3,) applied stride u_r + upsilon* [m, rad, rad]
    upsilon: np.ndarray  # (3,) stride correction upsilon*_k
    delta: np.ndarray  # (3,) increment Delta upsilon*_k
    status: str  # "solved" or "fallback_<reason>"
    fallback: bool  # the stride comes from the fallback policy
    sqp_iters: int  # QPs solved in this step
    solve_ms: float  # [ms] wall time of the step
    active: np.ndarray  # (12,) bool, limb constraints active at u ([L_s,1..6, q1,1..6])
    converged: bool = False  # SQP stopped on the step tolerance
    qp_iters: int = 0  # ADMM iterations summed over the SQP iterations
    line_search_alpha: float = 1.0  # fraction of the last SQP increment applied
    delta_horizon: np.ndarray | None = None  # (N_c, 3) all increments of the solution


class _LeanOSQP(osqp.OSQP):
    """``osqp.OSQP`` whose ``update`` and ``solve`` go straight to the compiled solver.

    The wrapper's own ``update``/``solve`` spend about 40 us of Python per call on what
    this controller does not use (caches for OSQP's derivative API, a namespace with
    every field of the info); the data, the solver and the result are the same. The
    compiled object is osqp's private ``OSQP._solver`` (osqp 1.x), so :meth:`setup`
    checks it once: the calls used here must exist, and on a copy of the problem they
    must give exactly what the public ``update``/``solve`` give (:func:`_check_compiled`).
    Otherwise it raises :class:`~controllers.exceptions.SolverError` rather than let
    every control step fail into a fallback. The derivative API is not available on
    this class.
    """

    _lean = None  # the compiled solver once set up (None: use the wrapper)

    def setup(self, P, q, A, l, u, **settings):
        super().setup(P, q, A, l, u, **settings)
        self._lean = _check_compiled(self, (P, q, A, l, u), settings)

    def update(self, **kwargs):
        ext = self._lean
        if ext is None or not _LEAN_UPDATE.issuperset(kwargs):
            return super().update(**kwargs)
        _compiled_update(ext, **kwargs)
        return None

    def solve(self, raise_error=False):
        ext = self._lean
        if ext is None or raise_error:
            return super().solve(raise_error=raise_error)
        return _compiled_solve(ext)


_LEAN_UPDATE = frozenset(("q", "l", "u", "Px", "Ax"))  # the fields _compiled_update takes
_COMPILED_CALLS = ("update_data_vec", "update_data_mat", "solve", "info", "solution")


def _compiled_update(ext, q=None, l=None, u=None, Px=None, Ax=None) -> None:
    """What ``osqp.OSQP.update`` does with these fields, on the compiled solver ``ext``."""
    if l is not None:
        l = np.maximum(l, -_OSQP_INFTY)
    if u is not None:
        u = np.minimum(u, _OSQP_INFTY)
    if q is not None or l is not None or u is not None:
        ext.update_data_vec(q=q, l=l, u=u)
    if Px is not None or Ax is not None:
        ext.update_data_mat(P_x=Px, P_i=None, A_x=Ax, A_i=None)


def _compiled_solve(ext) -> _QpResult:
    """What ``osqp.OSQP.solve`` returns (the fields used here), from the compiled solver."""
    ext.solve()
    info, sol = ext.info, ext.solution
    return _QpResult(x=sol.x, y=sol.y, info=info)


def _check_compiled(solver: osqp.OSQP, problem, settings):
    """osqp's compiled solver behind ``solver``, checked against the public wrapper.

    Two fresh ``osqp.OSQP`` objects get ``problem`` = (P, q, A, l, u) and ``settings``
    (``solver`` itself is left as set up: a solve would move its ADMM state). One is
    driven through :func:`_compiled_update` / :func:`_compiled_solve`, the other
    through the public ``update`` / ``solve``, with the calls a control step makes (q,
    P, l, u and A, then l, u and A alone) on data with active bounds; status, iteration
    count, x and y must agree exactly.

    Raises:
        SolverError: ``OSQP._solver`` or one of its calls is missing, a call fails, or
            the two paths disagree.
    """
    version = getattr(osqp, "__version__", "?")
    where = f"controllers/mpc.py _LeanOSQP (osqp {version})"
    ext = getattr(solver, "_solver", None)
    missing = [name for name in _COMPILED_CALLS if not hasattr(ext, name)]
    if ext is None or missing:
        what = "OSQP._solver" if ext is None else f"OSQP._solver.{missing[0]}"
        raise SolverError(
            f"{where}: {what} is missing; the private API it calls changed (allowed: "
            f"an osqp whose OSQP._solver has {', '.join(_COMPILED_CALLS)})"
        )
    if float(solver.constant("OSQP_INFTY")) != _OSQP_INFTY:
        raise SolverError(
            f"{where}: OSQP_INFTY = {solver.constant('OSQP_INFTY')!r}, allowed {_OSQP_INFTY!r} "
            "(the bound clipping of the compiled path)"
        )
    p_mat, _, a_mat, lo, hi = problem
    p_up = sp.triu(p_mat, format="csc")  # what OSQP stores of P (sorted CSC)
    p_up.sort_indices()
    a_csc = sp.csc_matrix(a_mat)
    a_csc.sort_indices()
    scale = float(np.abs(p_up.diagonal()).mean()) or 1.0
    q_probe = 0.03 * scale * np.linspace(-1.0, 1.0, p_up.shape[0])  # some bounds active
    first = {"q": q_probe, "Px": p_up.data, "l": lo, "u": hi, "Ax": a_csc.data}
    then = {"l": lo, "u": hi, "Ax": a_csc.data}
    try:
        compiled, public = osqp.OSQP(), osqp.OSQP()
        for s in (compiled, public):
            s.setup(*problem, **settings)
        for kwargs in (first, then):
            _compiled_update(compiled._solver, **kwargs)
            public.update(**kwargs)
            ours = _compiled_solve(compiled._solver)
            theirs = public.solve(raise_error=False)
            same = (
                int(ours.info.status_val) == int(theirs.info.status_val)
                and int(ours.info.iter) == int(theirs.info.iter)
                and np.array_equal(np.asarray(ours.x), np.asarray(theirs.x))
                and np.array_equal(np.asarray(ours.y), np.asarray(theirs.y))
            )
            if not same:
                raise SolverError(
                    f"{where}: OSQP._solver gives status {ours.info.status_val}, "
                    f"{ours.info.iter} iterations, x = {np.asarray(ours.x).tolist()} where the "
                    f"public solve gives {theirs.info.status_val}, {theirs.info.iter}, "
                    f"{np.asarray(theirs.x).tolist()}; allowed: the same result"
                )
    except SolverError:
        raise
    except Exception as exc:  # noqa: BLE001 - a changed signature or attribute of the API
        raise SolverError(
            f"{where}: the compiled-solver calls fail ({type(exc).__name__}: {exc}); "
            "the private API they use changed"
        ) from exc
    return ext


class _QpResult(typing.NamedTuple):
    """What :meth:`_LeanOSQP.solve` returns: the fields of OSQP's result used here (a
    named tuple: cheaper to make than a dataclass, once per QP)."""

    x: np.ndarray
    y: np.ndarray
    info: object  # OSQP's info (status_val, status, iter, ...)


def _finite(a: np.ndarray) -> bool:
    """``np.isfinite(a).all()`` for a small float array (scalar loop: fewer NumPy calls)."""
    return all(map(math.isfinite, a.ravel().tolist()))


def _vec3(v) -> np.ndarray:
    """``v`` as a float (3,) array (possibly a view: never written to), NaN if unreadable."""
    try:
        return np.asarray(v, dtype=float).reshape(3)
    except (TypeError, ValueError):
        return np.full(3, np.nan)


def _matches_limb_module(kernel, geom: RobotGeometry, n: int = 64, tol: float = 1e-12) -> bool:
    """``kernel`` agrees with :func:`limb_constraints` on ``n`` fixed pseudo-random strides."""
    rng = np.random.default_rng(0)
    u = rng.uniform([-0.4, -np.pi, -0.8], [0.4, np.pi, 0.8], size=(n, 3))
    g_ref, j_ref = limb_constraints(u, geom)
    g, jac = kernel.with_jacobian(u)
    dq = wrap_angle(g[:, 6:] - g_ref[:, 6:])
    return bool(
        np.max(np.abs(g[:, :6] - g_ref[:, :6])) <= tol
        and np.max(np.abs(dq)) <= tol
        and np.max(np.abs(jac - j_ref)) <= tol * 1e3
    )


class _LimbReference:
    """:func:`controllers.limb.limb_constraints` behind the kernels' interface."""

    def __init__(self, geom: RobotGeometry):
        self.geom = geom

    def values(self, u) -> np.ndarray:
        return limb_constraints(u, self.geom, jacobian=False)

    def with_jacobian(self, u):
        return limb_constraints(np.asarray(u, dtype=float).reshape(-1, 3), self.geom)


class StrideMpc:
    """The constrained MPC of Eq. 12-15 (see the module docstring for every choice)."""

    def __init__(self, geom: RobotGeometry, config: MpcConfig = MpcConfig(), limb=None):
        """Build the constant parts of the QP and set OSQP up once (fixed sparsity).

        Args:
            geom: robot geometry.
            config: the MPC's settings.
            limb: the default limb functions of a gait other than the tripod (e.g.
                :meth:`controllers.limb.GaitLimbKernel.period_start`); its ``legs`` fix
                the number of limb rows, and every kernel passed to :meth:`step` must
                have the same. ``None``: the tripod's Eq. 8-11 (12 rows).

        Raises:
            SolverError: the limb bounds exclude the zero stride (margins too large).
        """
        self.geom = geom
        self.config = c = config
        n_c = c.n_c
        self._n = n = _NU * n_c
        self._n_moves = n_c if c.limb_all_moves else 1
        self.limb_bounds = LimbBounds.from_geometry(
            geom, stretch_max=geom.s_hor_max - c.stretch_margin, yaw_margin=c.yaw_margin
        )
        # Eq. 8-11 at the semi-period: the period kernel at a period start (the paper's
        # assumption) is exactly these functions; checked here against limb.py itself.
        if limb is None:
            kernel = PeriodLimbKernel(geom, PeriodState.period_start(geom))
            self._limb = kernel if _matches_limb_module(kernel, geom) else _LimbReference(geom)
            self._row_legs = None  # rows = [L_s,1..6, q1,1..6]
            row_lo, row_hi = self.limb_bounds.lower, self.limb_bounds.upper
            g0 = limb_constraints(np.zeros(3), geom, jacobian=False)
        else:
            self._limb = limb
            self._row_legs = np.asarray(limb.legs, dtype=int)
            row_lo, row_hi = row_bounds(self.limb_bounds, self._row_legs)
            g0 = limb.values(np.zeros(3))[: row_lo.shape[0]]
        if not np.all((g0 >= row_lo) & (g0 <= row_hi)):
            raise SolverError(
                "controllers/mpc.py MpcConfig.stretch_margin/yaw_margin: the zero stride "
                f"violates the limb bounds; allowed stretch_margin < "
                f"{geom.s_hor_max - geom.nominal_stretch:.4f} m, yaw_margin <= "
                f"{min(geom.joint_upper[0], -geom.joint_lower[0]):.4f} rad"
            )
        # A kernel's own rows after the limb rows (controllers.loads_model.StackedKernel:
        # the load constraints), with their constant bounds; only the limb rows are
        # reported in MpcResult.active.
        extra = getattr(limb, "extra_bounds", None)
        if extra is not None:
            row_lo = np.concatenate([row_lo, np.asarray(extra[0], dtype=float)])
            row_hi = np.concatenate([row_hi, np.asarray(extra[1], dtype=float)])
        self._ng = row_lo.shape[0]  # constrained rows per move
        self._row_lo, self._row_hi = row_lo, row_hi
        self._lo_tol = row_lo - c.feas_tol
        self._hi_tol = row_hi + c.feas_tol
        self._lo_active = row_lo + c.active_tol  # reported active within active_tol
        self._hi_active = row_hi - c.active_tol
        if self._row_legs is not None:  # the flag (L_s or q1 of a leg) of each event row
            self._row_flag_of = np.concatenate([self._row_legs, self._row_legs + 6])
        self._tile_nu = np.tile(np.arange(_NU), n_c)  # index that tiles a (3,) over N_c
        self._lo_limb = np.tile(row_lo, self._n_moves)
        self._hi_limb = np.tile(row_hi, self._n_moves)
        self._q_diag = np.tile(np.asarray(c.q_weight, dtype=float), c.n_p)
        self._q_col = self._q_diag[:, None].copy()
        self._r2_mat = np.diag(2.0 * np.tile(np.asarray(c.r_weight, dtype=float), n_c))
        self._nil_cost = NilpotentCost(c.n_p, n_c, c.q_weight)
        self._ups_min = np.tile(np.asarray(c.upsilon_min, dtype=float), n_c)
        self._ups_max = np.tile(np.asarray(c.upsilon_max, dtype=float), n_c)
        self._del_min = np.tile(np.asarray(c.delta_min, dtype=float), n_c)
        self._del_max = np.tile(np.asarray(c.delta_max, dtype=float), n_c)
        # mask[n, m] = 1 where move n depends on increment m (m <= n): I~ row blocks.
        self._move_mask = np.tril(np.ones((self._n_moves, n_c)))
        # Rows: [upsilon bounds (n); delta bounds (n); limb (12 n_moves)].
        self._r_ups = slice(0, n)
        self._r_del = slice(n, 2 * n)
        self._r_limb = slice(2 * n, 2 * n + self._ng * self._n_moves)
        m = 2 * n + self._ng * self._n_moves
        self._m = m
        self._A = np.zeros((m, n), order="F")
        self._A[self._r_ups] = np.kron(np.tril(np.ones((n_c, n_c))), np.eye(_NU))
        self._A[self._r_del] = np.eye(n)
        self._l = np.full(m, -np.inf)
        self._u = np.full(m, np.inf)
        self._l[self._r_ups], self._u[self._r_ups] = self._ups_min, self._ups_max
        self._l[self._r_del], self._u[self._r_del] = self._del_min, self._del_max
        # Upper triangle of P in CSC (column-major) order.
        self._p_cols, self._p_rows = np.tril_indices(n)
        self._p_flat = self._p_rows * n + self._p_cols  # the same entries of P.ravel()

        # Representative data for the setup (scaling is computed from it once).
        u_rep = np.array([0.2, 0.0, 0.0])
        a_rep, b_rep = error_model(np.zeros(3), u_rep, 0.5, 1.0)
        p_rep, _, _ = self._cost_terms(
            condense(*discretise(a_rep, b_rep, c.ts), c.n_p, c.n_c), np.zeros(3), np.zeros(3)
        )
        if c.limb_constraints:
            _, j_rep = self._limb.with_jacobian(np.tile(u_rep, (self._n_moves, 1)))
            self._A[self._r_limb] = self._limb_rows(j_rep)
        p_csc = sp.csc_matrix(
            (
                p_rep[self._p_rows, self._p_cols],
                self._p_rows,
                np.r_[0, np.cumsum(np.arange(1, n + 1))],
            ),
            shape=(n, n),
        )
        a_csc = sp.csc_matrix(
            (self._A.ravel(order="F"), np.tile(np.arange(m), n), np.arange(0, m * n + 1, m)),
            shape=(m, n),
        )
        self._eye_n = np.eye(n)
        self._eye3 = np.eye(_NU)
        self._kkt_limb_free = False  # the last accepted KKT point's set has no limb row
        self._kkt_dual = (np.zeros(0, dtype=int), None)  # its working rows and multipliers
        self._p_inv = None  # P^-1 of the current step (Schur-complement KKT solves)
        self._x_unc = np.zeros(n)  # unconstrained minimiser -P^-1 q of the current step
        self._dual_tol = 0.0
        self._p = None  # P of the current step (the dense solvers take it whole)
        self._dense = None  # the dense active-set solver (MpcConfig.qp_solver), if any
        self._solver = None  # OSQP, if that is the solver
        # QPs at OSQP's iteration limit solved exactly from its last iterate's active set
        # (StrideMpc._recovered) since the MPC was made; each would have been a fallback.
        self.qp_recoveries = 0
        if c.qp_solver != "osqp":
            self._dense = make_dense_solver(c.qp_solver, m, self._r_del)
            self.reset()
            return
        self._solver = _LeanOSQP()
        self._solver.setup(
            P=p_csc,
            q=np.zeros(n),
            A=a_csc,
            l=self._l.copy(),
            u=self._u.copy(),
            verbose=False,
            polishing=False,
            warm_starting=True,
            eps_abs=c.osqp_eps_abs,
            eps_rel=c.osqp_eps_rel,
            max_iter=c.osqp_max_iter,
            check_termination=c.osqp_check_termination,
            scaling=c.osqp_scaling,
            rho=c.osqp_rho,
            adaptive_rho=c.osqp_adaptive_rho,
            adaptive_rho_interval=c.osqp_adaptive_rho_interval,
        )
        self.reset()

    # ---- public ----------------------------------------------------------------------
    def reset(self) -> None:
        """Forget the SQP warm start (the previous solution)."""
        self._x_warm = np.zeros(self._n)
        self._relax_next = False  # start the next step with the relaxation (no limb rows)
        # MpcConfig.qp_hot_start: the last step's last QP, ((low, up) its final active
        # set, x its solution, (working rows, multipliers)); None after a reset
        self._hot = None
        self._solver_ran = True  # the solver solved a QP in the last step (else stale)
        if self._solver is not None:
            self._solver.warm_start(x=np.zeros(self._n), y=np.zeros(self._m))

    @property
    def warm_start(self) -> np.ndarray:
        """The SQP linearisation point x^0 the next :meth:`step` starts from (3 N_c,)."""
        return self._x_warm.copy()

    def prediction(self, z_ref, u_ref, gamma, gamma_dot) -> CondensedPrediction:
        """Eq. 4, 12, 13: the condensed prediction at the reference (z_ref, u_ref)."""
        a, b = error_model(z_ref, u_ref, gamma, gamma_dot)
        return condense(*discretise(a, b, self.config.ts), self.config.n_p, self.config.n_c)

    def qp_cost(self, xi, z_ref, u_ref, gamma, gamma_dot, upsilon_prev):
        """Eq. 14 as ``J(x) = 1/2 x^T P x + q^T x + const`` in the increments x.

        Returns:
            ``(P (3N_c, 3N_c), q (3N_c,), const)``.
        """
        pred = self.prediction(z_ref, u_ref, gamma, gamma_dot)
        return self._cost_terms(pred, _vec3(xi), _vec3(upsilon_prev))

    def step(self, xi, z_ref, u_ref, gamma, gamma_dot, upsilon_prev, limb=None) -> MpcResult:
        """One control step: the stride to apply now and its diagnostics.

        Args:
            xi: tracking error z - z_ref (3,) [m, m, rad], heading wrapped by the caller.
            z_ref: reference pose at this instant (3,) (enters A and B via v, Eq. 4).
            u_ref: reference stride (3,) [m, rad, rad].
            gamma: Gamma_B at this instant [-].
            gamma_dot: dGamma_B/dt [1/s].
            upsilon_prev: upsilon_{k-1} (3,), the correction applied at the previous step.
            limb: the limb functions for this step (an object with ``values(u)`` and
                ``with_jacobian(u)``, e.g. :class:`controllers.limb.PeriodLimbKernel`
                for where the gait really stands in the period); ``None`` = Eq. 8-11
                at the semi-period as in the paper.

        Returns:
            :class:`MpcResult`; never raises, never returns a non-finite stride.
        """
        if limb is None:
            return self._step(xi, z_ref, u_ref, gamma, gamma_dot, upsilon_prev)
        default = self._limb
        self._limb = limb
        try:
            return self._step(xi, z_ref, u_ref, gamma, gamma_dot, upsilon_prev)
        finally:
            self._limb = default

    def _step(self, xi, z_ref, u_ref, gamma, gamma_dot, upsilon_prev) -> MpcResult:
        t0 = time.perf_counter()
        u_ref_v = _vec3(u_ref)
        ups_prev_v = _vec3(upsilon_prev)
        try:
            xi_v = _vec3(xi)
            z_ref_v = _vec3(z_ref)
            gamma_f = float(gamma)
            gamma_dot_f = float(gamma_dot)
            finite = (
                math.isfinite(gamma_f)
                and math.isfinite(gamma_dot_f)
                and _finite(xi_v)
                and _finite(z_ref_v)
                and _finite(u_ref_v)
                and _finite(ups_prev_v)
            )
            if not finite:
                return self._fallback("fallback_nonfinite", u_ref_v, ups_prev_v, t0, 0, 0)
            return self._solve(xi_v, z_ref_v, u_ref_v, gamma_f, gamma_dot_f, ups_prev_v, t0)
        except Exception:  # noqa: BLE001 - the control loop must never see an exception
            return self._fallback("fallback_exception", u_ref_v, ups_prev_v, t0, 0, 0)

    # ---- internals -----------------------------------------------------------------
    def _cost_terms(self, pred: CondensedPrediction, xi, ups_prev, with_const=True):
        ht = pred.H_tilde
        qh = ht * self._q_col
        p = 2.0 * (ht.T @ qh) + self._r2_mat
        e0 = pred.g_tilde @ xi + pred.h_tilde @ ups_prev  # free response of Eq. 13
        q = 2.0 * (qh.T @ e0)
        const = float(e0 @ (self._q_diag * e0)) if with_const else 0.0
        return p, q, const

    def _limb_rows(self, jac):
        """Rows d g(u_n) / d x for the moves n: J_n in the blocks m <= n, shape (12 N, 3 N_c)."""
        rows = jac[:, :, None, :] * self._move_mask[:, None, :, None]
        return rows.reshape(self._ng * self._n_moves, self._n)

    def _feasible(self, g) -> np.ndarray:
        """Nonlinear limb constraints satisfied within ``feas_tol`` (per stride of ``g``)."""
        return ((g >= self._lo_tol) & (g <= self._hi_tol)).all(axis=-1)

    def _all_feasible(self, g) -> bool:
        """``self._feasible(g).all()``: every stride of ``g`` satisfies them."""
        return bool(((g >= self._lo_tol) & (g <= self._hi_tol)).all())

    def _active(self, u) -> np.ndarray:
        if not self.config.limb_constraints:
            return np.zeros(_NG, dtype=bool)
        return self._active_from(self._limb.values(u))

    def _active_from(self, g) -> np.ndarray:
        if g is None:
            return np.zeros(_NG, dtype=bool)
        flags = (g >= self._hi_active) | (g <= self._lo_active)
        if self._row_legs is None:
            return flags
        # Rows of a gait's events: a leg's stretch (yaw) is active if any of its rows is.
        out = np.zeros(_NG, dtype=bool)
        out[self._row_flag_of[flags[: self._row_flag_of.shape[0]]]] = True
        return out

    def _solve(self, xi, z_ref, u_ref, gamma, gamma_dot, ups_prev, t0) -> MpcResult:
        c = self.config
        a, b = error_model(z_ref, u_ref, gamma, gamma_dot)
        g_mat, h_mat = self._eye3 + c.ts * a, c.ts * b  # discretise (Eq. 12), inline
        closed = self._nil_cost.terms(g_mat, h_mat, xi, ups_prev)
        if closed is not None:  # Eq. 4's (G - I)^2 = 0: the closed form
            p = 2.0 * closed[0] + self._r2_mat
            q = 2.0 * closed[1]
        else:
            pred = condense(g_mat, h_mat, c.n_p, c.n_c)
            p, q, _ = self._cost_terms(pred, xi, ups_prev, with_const=False)
        if not math.isfinite(float(p.sum() + q.sum())):  # NaN or inf anywhere in P, q
            return self._fallback("fallback_nonfinite", u_ref, ups_prev, t0, 0, 0)
        ups_tiled = ups_prev[self._tile_nu]
        self._l[self._r_ups] = self._ups_min - ups_tiled
        self._u[self._r_ups] = self._ups_max - ups_tiled
        base = u_ref + ups_prev
        limb_on = c.limb_constraints
        px = p.ravel().take(self._p_flat)  # the upper triangle in CSC order
        self._p = p
        # P^-1 by Cholesky (P = 2 (H~^T Q~ H~ + R~) is positive definite when R > 0).
        _, p_inv, info = lapack.dposv(p, self._eye_n)
        self._p_inv = p_inv if info == 0 else None
        if info == 0:
            self._x_unc = -(p_inv @ q)
        self._dual_tol = 1e-8 * (1.0 + max(map(abs, q.tolist())))  # q is finite here

        x = self._x_warm
        g_x = None  # limb functions of the applied move of x
        x_ok = False  # every constrained move of x satisfies the nonlinear limb constraints
        safe_x = None  # latest iterate whose applied move does
        # The relaxation first (limb rows left out) when the last step ended with no limb
        # row active: if its optimum meets the limb constraints it is the solution, and
        # the linearisation is not needed (module docstring).
        relaxed = limb_on and self._relax_next and c.sqp_max_iter >= 2
        if relaxed:
            self._l[self._r_limb] = -_OSQP_INFTY
            self._u[self._r_limb] = _OSQP_INFTY
        elif limb_on:
            state = self._linearised(base, x)
            if state is None:
                return self._fallback("fallback_nonfinite", u_ref, ups_prev, t0, 0, 0)
            g_x, x_ok, applied_ok = state
            safe_x = x if applied_ok else None
        work = None  # active set (lower, upper) of the last QP, when solved exactly
        limb_free = False  # the last QP's exact active set holds no limb row
        qp_iters = 0
        converged = False
        solver_has_cost = False  # the solver holds this step's P and q
        rounds = _ACTIVE_SET_ROUNDS
        if self._hot is not None:  # qp_hot_start: the last step's final active set
            work = self._hot_guess()
            rounds = _HOT_START_ROUNDS
        it = 0
        while True:
            # The QP of SQP iteration it + 1, linearised at x: first a KKT solve on the
            # previous QP's active set (exact if that set is still optimal), else OSQP.
            x_new, work = self._kkt(*work, rounds=rounds) if work is not None else (None, None)
            rounds = _ACTIVE_SET_ROUNDS
            if x_new is None:
                # The solver's first QP of a step takes P and q (OSQP's update).
                if not solver_has_cost and not self._solver_ran:
                    self._warm_from_exact()  # hot-started steps left OSQP's start stale
                failed, n_iter, sol_x, sol_y = self._qp(q, px, not solver_has_cost)
                solver_has_cost = True
                qp_iters += n_iter
                if failed is not None:
                    # OSQP stopped at its iteration limit: its last iterate may still
                    # name the optimal active set, which the refinement then solves
                    # exactly (and verifies); only if it does not is the step a fallback.
                    x_new, work = self._recovered(sol_x, sol_y)
                    if x_new is None:
                        return self._fallback(failed, u_ref, ups_prev, t0, it + 1, qp_iters)
                else:
                    x_new = np.array(sol_x, dtype=float)
                    if not _finite(x_new):
                        return self._fallback(
                            "fallback_nonfinite", u_ref, ups_prev, t0, it + 1, qp_iters
                        )
                    if c.refine_active_set:
                        guess = self._active_set(x_new, np.asarray(sol_y, dtype=float))
                        x_exact, work = self._kkt(*guess)
                        if x_exact is not None:
                            x_new = x_exact
            it += 1
            if not limb_on:  # a plain QP: one iteration is exact
                x, converged = x_new, True
                break
            # No limb row in the exact active set of the QP: x_new minimises the cost
            # under the other (linear) rows alone, so if it also meets the nonlinear
            # limb constraints it solves the whole problem (module docstring). The
            # relaxation's limb rows are unbounded, so this is its acceptance test too.
            limb_free = work is not None and self._kkt_limb_free
            if limb_free or (x_ok and max(map(abs, (x_new - x).tolist())) <= c.sqp_tol):
                # Converged if the newest iterate passes the nonlinear check on every
                # constrained move; otherwise the linearisation is not accurate yet.
                g_new = self._limb.values(self._moves(base, x_new))
                if self._all_feasible(g_new):
                    x, g_x, converged = x_new, g_new[0], True
                    break
            if relaxed:  # the relaxation's optimum is not the solution: SQP from x^0
                relaxed = False
                work = None
            else:
                x = x_new
            state = self._linearised(base, x)
            if state is None:
                return self._fallback("fallback_nonfinite", u_ref, ups_prev, t0, it, qp_iters)
            g_x, x_ok, applied_ok = state
            if applied_ok:
                safe_x = x
            if it >= c.sqp_max_iter:
                break

        u = base + x[:_NU]
        alpha = 1.0
        status = "solved"
        fallback = False
        if limb_on and not converged and not self._feasible(g_x):
            anchor = base + safe_x[:_NU] if safe_x is not None else None
            if anchor is None:
                anchor = self._safe_stride(u_ref, ups_prev)
            u, alpha = self._largest_feasible(anchor, u)
            if alpha == 0.0:
                status, fallback = "fallback_line_search", True
            x = x.copy()
            x[:_NU] = u - base
            g_x = self._limb.values(u)
        self._relax_next = bool(limb_on and converged and limb_free)
        hot = c.qp_hot_start and converged and work is not None
        self._hot = (work, x, self._kkt_dual) if hot else None
        self._solver_ran = solver_has_cost
        if fallback:
            self.reset()
        else:
            warm = np.zeros(self._n)
            warm[:-_NU] = x[_NU:]
            self._x_warm = np.minimum(np.maximum(warm, self._del_min), self._del_max)
        return MpcResult(
            u=u,
            upsilon=ups_prev + x[:_NU],
            delta=x[:_NU].copy(),
            status=status,
            fallback=fallback,
            sqp_iters=it,
            solve_ms=(time.perf_counter() - t0) * 1e3,
            active=self._active_from(g_x),
            converged=converged,
            qp_iters=qp_iters,
            line_search_alpha=alpha,
            delta_horizon=x.reshape(c.n_c, _NU).copy(),
        )

    def _hot_guess(self):
        """The working set a step's first QP starts from (``qp_hot_start``): the last
        step's final active set without its limb rows (linearised elsewhere, or absent
        from this QP if it is the relaxation; the refinement adds those that bind)."""
        low, up = self._hot[0]  # the refinement's own copies, replaced at the step's end
        low[self._r_limb] = up[self._r_limb] = False
        return low, up

    def _warm_from_exact(self) -> None:
        """Start OSQP from the last step's exact solution: the primal and the
        multipliers of its last QP, as the solver would start from its own solution of
        that step had it solved it (the hot start skipped OSQP since)."""
        if self._solver is None or self._hot is None:
            return
        _, x, (idx, nu) = self._hot
        y = np.zeros(self._m)
        if idx.size:
            y[idx] = nu
        self._solver.warm_start(x=x, y=y)

    def _qp(self, q, px, new_cost):
        """Solve the current QP: ``(failure status or None, iterations, x, y)``; on a
        failure ``x`` and ``y`` are None, except at OSQP's iteration limit, where they
        are its last iterate (for :meth:`_recovered`)."""
        if self._dense is not None:
            return self._dense.solve(self._p, q, self._A, self._l, self._u)
        status, n_iter, sol_x, sol_y, info = self._osqp(q, px) if new_cost else self._osqp()
        if status not in _SOLVED:
            failed = _FAIL_STATUS.get(status, f"fallback_osqp_{info.status}")
            if status == _MAX_ITER:
                return failed, n_iter, sol_x, sol_y
            return failed, n_iter, None, None
        return None, n_iter, sol_x, sol_y

    def _recovered(self, sol_x, sol_y):
        """The QP's exact optimum from the active set of the failed solve's last iterate
        (:meth:`_qp` gives one only where OSQP stopped at its iteration limit): the
        refinement's result, which it returns only when it passes the optimality test
        (:meth:`_kkt`), in up to :data:`_RECOVERY_ROUNDS` rounds:
        ``(x, (low, up))`` with its active set, or ``(None, None)`` when there is no
        iterate, the refinement is off, the iterate is not finite or the refinement does
        not end on the optimum.
        """
        if sol_x is None or sol_y is None or not self.config.refine_active_set:
            return None, None
        x = np.array(sol_x, dtype=float)
        y = np.asarray(sol_y, dtype=float)
        if not (_finite(x) and _finite(y)):
            return None, None
        x_exact, work = self._kkt(*self._active_set(x, y), rounds=_RECOVERY_ROUNDS)
        if x_exact is not None:
            self.qp_recoveries += 1
        return x_exact, work

    def _osqp(self, q=None, px=None):
        """Load the current QP into OSQP (``q`` and ``P`` only when given) and solve it.

        Returns:
            ``(status_val, iterations, x, y, info)``.
        """
        solver = self._solver
        if q is None:
            solver.update(l=self._l, u=self._u, Ax=self._A.ravel(order="F"))
        else:
            solver.update(q=q, l=self._l, u=self._u, Px=px, Ax=self._A.ravel(order="F"))
        res = solver.solve(raise_error=False)
        info, x, y = res.info, res.x, res.y
        tiny = np.abs(y) < _DUAL_FLUSH
        if np.count_nonzero(tiny) and np.count_nonzero(y[tiny]):  # decayed duals: exact 0
            solver.warm_start(y=np.where(tiny, 0.0, y))
        return int(info.status_val), int(info.iter), x, y, info

    def _moves(self, base, x):
        """The constrained moves ``u_n = u_r + upsilon_{k-1} + sum_{i<=n} Delta upsilon_i``."""
        return base + x.reshape(self.config.n_c, _NU).cumsum(axis=0)[: self._n_moves]

    def _linearised(self, base, x):
        """:meth:`_linearise` at ``x`` and the nonlinear check of its moves.

        Returns:
            ``(g of the applied move, all moves feasible, applied move feasible)``, or
            ``None`` if the limb functions are not finite.
        """
        g = self._linearise(base, x)
        if g is None:
            return None
        ok = (g >= self._lo_tol) & (g <= self._hi_tol)  # as _feasible, per row
        all_ok = bool(ok.all())
        return g[0], all_ok, all_ok or bool(ok[0].all())

    def _linearise(self, base, x):
        """Limb functions at the moves of ``x``; writes their linearisation into A, l, u.

        Returns ``g`` of shape (n_moves, 12), or ``None`` if it is not finite.
        """
        g, jac = self._limb.with_jacobian(self._moves(base, x))
        rows = self._limb_rows(jac)
        offset = rows @ x - g.ravel()  # NaN/inf anywhere in g or the Jacobian shows here
        if not _finite(offset):
            return None
        self._A[self._r_limb] = rows
        self._l[self._r_limb] = self._lo_limb + offset
        self._u[self._r_limb] = self._hi_limb + offset
        return g

    def _active_set(self, x, y):
        """OSQP's active set at (x, y): rows on their lower / upper bound."""
        r = self._A @ x
        return (r - self._l) < -y, (self._u - r) < y

    def _kkt(self, low, up, rounds: int = _ACTIVE_SET_ROUNDS):
        """Exact minimiser of the current QP, starting from the active set ``low``/``up``.

        Each round solves the equality-constrained QP on the working set by the Schur
        complement on the step's ``P^-1`` (``x = x_u - P^-1 A_w^T nu``,
        ``(A_w P^-1 A_w^T) nu = A_w x_u - b_w``, ``x_u = -P^-1 q``), then drops the row
        with the worst wrong-sign multiplier or adds the most violated row (a few rounds
        of a primal-dual active-set method). The result is returned only when it is the
        QP optimum — multipliers of the right sign (``nu >= 0`` on upper, ``<= 0`` on
        lower bounds) and every row within 1e-9 of its bounds.

        Returns:
            ``(x, (low, up))`` with the final active set, or ``(None, None)``.
        """
        if self._p_inv is None:
            return None, None
        low, up = low.copy(), up.copy()
        for _ in range(rounds):
            idx = (low | up).nonzero()[0]
            if idx.size == 0:
                xs = self._x_unc
                nu = None
            else:
                aa = self._A[idx]
                is_low = low[idx]
                ap = aa @ self._p_inv
                schur = ap @ aa.T
                rhs = aa @ self._x_unc - np.where(is_low, self._l[idx], self._u[idx])
                _, _, nu, info = lapack.dgesv(schur, rhs)
                if info != 0:
                    # Dependent rows (e.g. an upsilon row equal to the sum of two delta
                    # rows): the least-squares multipliers.
                    nu = np.linalg.lstsq(schur, rhs)[0]
                wrong = np.where(is_low, nu, -nu)  # > 0 where the sign is wrong
                j = int(wrong.argmax())
                if wrong[j] > self._dual_tol:
                    low[idx[j]] = up[idx[j]] = False
                    continue
                xs = self._x_unc - ap.T @ nu
            r = self._A @ xs
            below, above = self._l - r, r - self._u
            viol = np.maximum(below, above)
            j = int(viol.argmax())
            if not viol[j] > _REFINE_TOL:  # also False for NaN: checked below
                if _finite(xs):
                    # the limb rows are the last ones: none in the set if its last is not
                    self._kkt_limb_free = idx.size == 0 or int(idx[-1]) < self._r_limb.start
                    self._kkt_dual = (idx, nu)  # its multipliers (OSQP's sign convention)
                    return xs, (low, up)
                return None, None
            if below[j] > above[j]:
                low[j] = True
            else:
                up[j] = True
        return None, None

    def _largest_feasible(self, u_from, u_to):
        """Largest alpha in [0, 1] found with ``u_from + alpha (u_to - u_from)`` feasible.

        ``u_from`` must be feasible. Vectorised bisection: each round evaluates the limb
        functions at 16 points of the current bracket at once.
        """
        d = u_to - u_from
        lo, hi = 0.0, 1.0
        for _ in range(_BISECTION_ROUNDS):
            alphas = np.linspace(lo, hi, _BISECTION_POINTS + 1)[1:]
            g = self._limb.values(u_from + alphas[:, None] * d)
            ok = self._feasible(g)
            if ok[-1]:
                lo = hi
                break
            idx = np.flatnonzero(ok)
            if idx.size:
                lo, hi = float(alphas[idx[-1]]), float(alphas[idx[-1] + 1])
            else:
                hi = float(alphas[0])
        return u_from + lo * d, lo

    def _safe_stride(self, u_ref, ups_prev) -> np.ndarray:
        """The fallback stride of the module docstring (always finite and feasible)."""
        ref_ok = np.isfinite(u_ref).all()
        hold = u_ref + ups_prev
        hold_ok = np.isfinite(hold).all()
        if not self.config.limb_constraints:
            return hold if hold_ok else (u_ref.copy() if ref_ok else np.zeros(_NU))
        if hold_ok and self._feasible(self._limb.values(hold)):
            return hold
        if ref_ok and self._feasible(self._limb.values(u_ref)):
            return self._largest_feasible(u_ref, hold)[0] if hold_ok else u_ref.copy()
        if ref_ok:
            return self._largest_feasible(np.zeros(_NU), u_ref)[0]
        return np.zeros(_NU)

    def _fallback(self, status, u_ref, ups_prev, t0, sqp_iters, qp_iters) -> MpcResult:
        try:
            u = self._safe_stride(u_ref, ups_prev)
            active = self._active(u)
        except Exception:  # noqa: BLE001 - the zero stride is feasible by construction
            u = np.zeros(_NU)
            active = np.zeros(_NG, dtype=bool)
        if not np.isfinite(u).all():
            u = np.zeros(_NU)
        upsilon = u - u_ref if np.isfinite(u_ref).all() else np.zeros(_NU)
        delta = upsilon - ups_prev if np.isfinite(ups_prev).all() else np.zeros(_NU)
        try:
            self.reset()
        except Exception:  # noqa: BLE001 - a broken warm start must not escape either
            self._x_warm = np.zeros(self._n)
        horizon = np.zeros((self.config.n_c, _NU))
        horizon[0] = delta
        return MpcResult(
            u=u,
            upsilon=upsilon,
            delta=delta,
            status=status,
            fallback=True,
            sqp_iters=sqp_iters,
            solve_ms=(time.perf_counter() - t0) * 1e3,
            active=active,
            converged=False,
            qp_iters=qp_iters,
            line_search_alpha=0.0,
            delta_horizon=horizon,
        )
