"""The fixed-integer NLP (docs/model.md (41)): the nonlinear index (28) under the LP's own constraints, by Ipopt.

Why: the LP prices every delay at its bound Δ (the linear index), so it pushes departures towards the latest
allowed time (docs/model.md (27)); the paper's learning + NLP variants (IV, VI) keep the predicted integers and
re-optimise the continuous variables on the index the evaluation measures. The rows and bounds are exactly the
LP's (:func:`service.mpc.problem.build_problem`) with the integer columns fixed by bounds, so the LP solution with
the same integers is a feasible start point, and Ipopt starts there.

The objective over the free services ``(p, k >= 2)`` of every line, in the problem's columns (times from t_ref)::

    w1 [n (d - d_pre) + (nb - dep) (d_pre + T - d)] + w2 E l

is a quadratic form with three bilinear terms per service (``n d``, ``nb d``, ``dep d``). It is nonconvex, so
Ipopt finds a local optimum; the result is the better of that point and the start. The energy part is the LP's
own cost on the unit columns plus its constant (the known compositions): the same numbers, in one place.

This is the only module that imports casadi (the optional extra ``nlp``).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, replace

# One thread, as HiGHS runs (threads=1), so CPU per control step compares across methods: casadi's bundled
# OpenBLAS (under Ipopt's MUMPS) reads this when it is first loaded. A value set by the user wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import casadi
import numpy as np

from service.mpc.episode import Answer, EpisodeController, NoSchedule, timed
from service.mpc.highs import HighsModel
from service.mpc.problem import Problem, build_problem, integer_values, schedule
from service.mpc.results import MpcResult, SolveStatus
from service.mpc.state import HISTORY, Integers, MpcState
from service.mpc.validation import check_state
from service.network.case import Network

FEAS_TOL = 1e-6  # s or passengers: Ipopt's constraint tolerance, and the most a returned point may violate a row
IPOPT = {
    "ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": False,
    # Ipopt relaxes bounds by 1e-8 relative by default: ~1e-4 s on a departure window, more than the checker's
    # tolerance. Keep them exact.
    "ipopt.bound_relax_factor": 0.0,
    "ipopt.hessian_constant": "yes", "ipopt.jac_c_constant": "yes", "ipopt.jac_d_constant": "yes",
    # Early termination, the paper's rule in Ipopt's terms (docs/model.md (41): stop once the objective stops
    # improving): on some Beijing states the multipliers grow without limit (dual infeasibility 1e11-1e14 once
    # the barrier is small), no dual tolerance is ever met, and Ipopt crawls for hundreds of iterations
    # (361-637 measured) for < 0.01 % of the objective. So "acceptable" = feasible, complementarity <= 1e-2 and a relative
    # objective change < 1e-5 for 5 iterations, whatever the dual infeasibility.
    "ipopt.tol": 1e-6, "ipopt.acceptable_iter": 5, "ipopt.acceptable_obj_change_tol": 1e-5,
    "ipopt.acceptable_tol": 1e20, "ipopt.acceptable_dual_inf_tol": 1e20,
    "ipopt.constr_viol_tol": FEAS_TOL, "ipopt.acceptable_constr_viol_tol": FEAS_TOL,
}
# Ipopt's return statuses as outcomes (the acceptable level is the early termination above); any other
# (restoration failure, an evaluation error) is an error.
_STATUS = {
    "Solve_Succeeded": SolveStatus.OPTIMAL,
    "Solved_To_Acceptable_Level": SolveStatus.OPTIMAL,
    "Maximum_WallTime_Exceeded": SolveStatus.TIME_LIMIT,
    "Maximum_CpuTime_Exceeded": SolveStatus.TIME_LIMIT,
    "Maximum_Iterations_Exceeded": SolveStatus.TIME_LIMIT,
    "Infeasible_Problem_Detected": SolveStatus.INFEASIBLE,
}


@dataclass(frozen=True)
class Quadratic:
    """``f(x) = sum(q_val * x[q_row] * x[q_col]) + c.x + c0``, one entry of ``q_*`` per bilinear term."""

    q_row: np.ndarray
    q_col: np.ndarray
    q_val: np.ndarray
    c: np.ndarray
    c0: float

    def __call__(self, x: np.ndarray) -> float:
        return float((self.q_val * x[self.q_row] * x[self.q_col]).sum() + self.c @ x + self.c0)

    def casadi(self, x: casadi.MX) -> casadi.MX:
        n = x.shape[0]
        Q = casadi.DM.triplet(self.q_row.tolist(), self.q_col.tolist(), self.q_val.tolist(), n, n)
        return casadi.bilin(Q, x, x) + casadi.dot(casadi.DM(self.c), x) + self.c0


def nonlinear_objective(network: Network, problem: Problem) -> Quadratic:
    """The index of docs/model.md (28) (as ``cost.nonlinear_cost``) over the LP cost's free services and columns."""
    w, T = network.cost, network.timetable.interval
    rows, cols, vals = [], [], []
    c = np.zeros(len(problem.cost))
    for lay in problem.layout:
        d, n, nb, dep = (lay.blocks[b][:, HISTORY:].ravel() for b in ("d", "n", "nb", "dep"))
        dpre = lay.scheduled[:, HISTORY:].ravel()
        nxt = dpre + T  # the next scheduled departure
        one = np.full(d.size, w.w1)
        rows += [n, nb, dep]  # w1 [n d - nb d + dep d] ...
        cols += [d, d, d]
        vals += [one, -one, one]
        c[n] -= w.w1 * dpre  # ... - w1 n d_pre + w1 (nb - dep) d_pre_next (each column once: no add.at needed)
        c[nb] += w.w1 * nxt
        c[dep] -= w.w1 * nxt
    c[problem.integer] += problem.cost[problem.integer]  # w2 E l: the LP's energy cost on the unit columns
    return Quadratic(np.concatenate(rows), np.concatenate(cols), np.concatenate(vals), c, float(problem.offset))


def _entry_columns(problem: Problem) -> np.ndarray:
    """The column of every stored matrix entry (the CSC arrays hold only the rows)."""
    return np.repeat(np.arange(len(problem.cost)), np.diff(problem.a_start))


def violation(problem: Problem, x: np.ndarray) -> float:
    """Largest violation of the problem's column bounds and rows at ``x`` (s or passengers)."""
    col = _entry_columns(problem)
    ax = np.bincount(problem.a_index, weights=problem.a_value * x[col], minlength=len(problem.row_lower))
    return float(max(0.0, np.max(problem.col_lower - x), np.max(x - problem.col_upper),
                     np.max(problem.row_lower - ax), np.max(ax - problem.row_upper)))


class NlpModel:
    """One state's NLP as an Ipopt solver over all columns; ``solve`` fixes the integers by bounds."""

    def __init__(self, network: Network, problem: Problem, options: dict | None = None):
        self.problem = problem
        self.objective = nonlinear_objective(network, problem)
        nrow, ncol = problem.shape
        # Rows over fixed columns only (history, integers) are constants the start satisfies; left in, they are
        # zero rows of Ipopt's Jacobian (rank deficient). ``violation`` still checks them.
        fixed = problem.col_lower == problem.col_upper
        fixed[problem.integer] = True
        col = _entry_columns(problem)
        self.rows = np.flatnonzero(np.bincount(problem.a_index, weights=~fixed[col], minlength=nrow) > 0)
        new = np.full(nrow, -1)
        new[self.rows] = np.arange(self.rows.size)
        keep = new[problem.a_index] >= 0
        start = np.concatenate([[0], np.cumsum(np.bincount(col[keep], minlength=ncol))])
        A = casadi.DM(casadi.Sparsity(self.rows.size, ncol, start.tolist(), new[problem.a_index][keep].tolist()),
                      problem.a_value[keep].tolist())
        x = casadi.MX.sym("x", ncol)
        self._nlp = {"x": x, "f": self.objective.casadi(x), "g": casadi.mtimes(A, x)}
        self._options = IPOPT | (options or {})

    def solve(self, integers: Integers, x0: np.ndarray, time_limit: float = 240.0) -> MpcResult:
        """Start from ``x0`` (a feasible point with these integers, e.g. the LP's solution).

        The status is Ipopt's (``optimal`` for a local optimum, also when reached to the acceptable level;
        ``time_limit`` when stopped early). The point returned is the better of Ipopt's last iterate, if it is
        feasible, and ``x0``: a local solver may stop at a worse stationary point of a nonconvex objective.
        """
        p = self.problem
        lbx, ubx = p.col_lower.copy(), p.col_upper.copy()
        idx, val = integer_values(p, integers)
        lbx[idx] = ubx[idx] = val
        x0 = np.clip(x0, lbx, ubx)
        t0 = time.perf_counter()
        solver = casadi.nlpsol("nlp", "ipopt", self._nlp,
                               self._options | {"ipopt.max_wall_time": float(max(time_limit, 1e-3))})
        try:
            sol = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=p.row_lower[self.rows], ubg=p.row_upper[self.rows])
        except RuntimeError:  # casadi raises where Ipopt itself fails (e.g. an evaluation error)
            return MpcResult(SolveStatus.ERROR, None, None, None, time.perf_counter() - t0, 0)
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        status = _STATUS.get(stats["return_status"], SolveStatus.ERROR)
        iterations = int(stats.get("iter_count", 0))
        if not status.feasible:
            return MpcResult(status, None, None, None, elapsed, iterations)
        x = np.clip(np.asarray(sol["x"]).ravel(), lbx, ubx)
        if violation(p, x) > FEAS_TOL or self.objective(x) > self.objective(x0):
            x = x0
        lines, _ = schedule(p, x)
        return MpcResult(status, self.objective(x), integers, lines, elapsed, iterations, primal=x)


def solve_nlp(network: Network, state: MpcState, integers: Integers, start: MpcResult | None = None,
              time_limit: float = 240.0) -> MpcResult:
    """The NLP of ``state`` with ``integers`` fixed, started from ``start`` (an LP result with these integers).

    Without a usable ``start`` the LP is solved first (cold) for the start point; an infeasible LP is returned as
    it is, since the NLP has the same feasible set. ``build_time`` is the assembly (and that LP, if solved);
    ``solve_time`` is casadi's set-up of Ipopt and the solve.
    """
    check_state(network, state)
    t0 = time.perf_counter()
    problem = build_problem(network, state)
    ncol = len(problem.cost)
    primal = None if start is None else start.primal
    if primal is None or primal.shape != (ncol,):
        start = HighsModel(problem).solve_fixed(integers, time_limit)
        if not start.status.feasible or start.primal is None:
            return start
        primal = start.primal
    model = NlpModel(network, problem)
    build = time.perf_counter() - t0
    res = model.solve(integers, primal, max(time_limit - build, 1e-3))
    return replace(res, build_time=build)


def nlp_controller(network: Network, inner: EpisodeController, time_limit: float = 240.0) -> EpisodeController:
    """The inner controller picks the integers (and its LP is the start); the NLP re-optimises the times.

    Learning + NLP (paper IV, VI): the served learned controller answers as always (first feasible network,
    else its fallback ladder), then the NLP with those integers gives the applied decision. Its source is the
    inner one with ``+nlp`` (or ``+lp`` where the NLP did not return a schedule and the LP's plan is applied);
    time and CPU cover both.
    """

    @timed
    def control(state: MpcState) -> Answer:
        out = inner(state)
        if out.decision is None or out.result is None or out.result.integers is None:
            return NoSchedule(out.status, out.reason or "the inner controller found no schedule")
        res = solve_nlp(network, state, out.result.integers, out.result, time_limit - out.time)
        if res.status.feasible:
            return res.decision(), f"{out.source}+nlp", res
        return out.decision, f"{out.source}+lp", out.result

    return control
