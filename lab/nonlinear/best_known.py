"""The best known schedule of a state on the nonlinear index, and the MINLP (II), as closed-loop controllers.

Why: the paper measures every method against (I), the MINLP on the nonlinear index (docs/model.md (28)) with a long
limit, so a gap is a distance to the best schedule known. Here no solver proves that optimum on Beijing in the
time a step may take, so (I) is the best of three candidates, each a schedule of the same window:

- ``milp``: the MILP's schedule (optimal on the *linear* index), priced on the nonlinear one;
- ``milp+nlp``: the MILP's integers with the times re-optimised by the NLP (Ipopt, projected where needed);
- ``minlp``: SCIP's MINLP started from both of those points, so it can only be better or equal.

The winner's name is the step's source (``best:<candidate>``), so a report says which one won each step.
Every point applied meets HiGHS's 1e-7 (SCIP's and Ipopt's points are projected onto the LP's feasible set at
their integers where they miss it; :func:`lab.nonlinear.nlp.project`), so no decision leads the plant into a
state that only a looser tolerance would accept.

Needs casadi and pyscipopt (the extras ``nlp`` and ``minlp``); SCIP runs in a child process of its own
(``lab.nonlinear.minlp.solve_minlp``), never beside casadi.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import numpy as np

from lab.nonlinear.minlp import TIME_LIMIT, MinlpReport, solve_minlp
from lab.nonlinear.nlp import HIGHS_TOL, NlpModel, project, violation
from lab.nonlinear.quadratic import nonlinear_objective
from lab.simulation.episode import Answer, EpisodeController, fallback_answer, timed
from service.errors import ArgumentError
from service.mpc.highs import HighsModel
from service.mpc.problem import Problem, build_problem, schedule
from service.mpc.results import MpcResult
from service.mpc.state import MpcState
from service.mpc.validation import check_state
from service.network.case import Network

MINLP_BENCHMARK_LIMIT = 600.0  # s, SCIP's limit inside (I): the paper's benchmark limit


@dataclass(frozen=True)
class Candidate:
    """One schedule of a window and its cost on the nonlinear index (docs/model.md (28))."""

    source: str
    result: MpcResult
    cost: float


def best_of(candidates: list[Candidate]) -> Candidate:
    """The cheapest candidate; a tie goes to the earlier one (the simpler method: MILP before NLP before MINLP)."""
    if not candidates:
        raise ArgumentError("best_of needs at least one candidate")
    return min(enumerate(candidates), key=lambda ic: (ic[1].cost, ic[0]))[1]


def minlp_point(
    network: Network,
    problem: Problem,
    starts: list[np.ndarray],
    time_limit: float,
    node_limit: int | None = None,
    log: str | None = None,
    source: str = "minlp",
) -> tuple[Candidate | None, MinlpReport]:
    """SCIP's best point from ``starts``, projected onto the LP's feasible set at its integers where it misses
    HiGHS's tolerance (then the source gets ``:projected``); None where SCIP or the projection gives no point."""
    res, report = solve_minlp(network, problem, starts, max(time_limit, 1.0), node_limit, log)
    if not res.status.feasible or res.primal is None or res.integers is None:
        return None, report
    f = nonlinear_objective(network, problem)
    x: np.ndarray | None = res.primal
    if violation(problem, res.primal) > HIGHS_TOL:
        x, source = project(problem, res.integers, f, res.primal), f"{source}:projected"
    if x is None:
        return None, report
    lines, _ = schedule(problem, x)
    return Candidate(source, replace(res, objective=f(x), lines=lines, primal=x), f(x)), report


def _milp(
    network: Network, state: MpcState, time_limit: float, mip_gap: float
) -> tuple[Problem, MpcResult, Candidate | None]:
    """The MILP of ``state`` and, where it has a solution, that solution as a candidate on the nonlinear index."""
    check_state(network, state)
    problem = build_problem(network, state)
    milp = HighsModel(problem).solve_milp(time_limit, mip_gap)
    if not milp.status.feasible or milp.primal is None:
        return problem, milp, None
    cost = nonlinear_objective(network, problem)(milp.primal)
    return problem, milp, Candidate("milp", replace(milp, objective=cost), cost)


def minlp_controller(
    network: Network, time_limit: float = TIME_LIMIT, mip_gap: float = 1e-3, node_limit: int | None = None
) -> EpisodeController:
    """(II): the MILP first (its solution is SCIP's start), then SCIP with the rest of ``time_limit``.

    Source ``minlp`` where SCIP's point is applied (``minlp:projected`` where it was projected), ``milp`` where
    SCIP found nothing better than its start, ``fallback:keep_order`` where the MILP has no solution.
    """

    @timed
    def control(state: MpcState) -> Answer:
        t0 = time.perf_counter()
        problem, _, start = _milp(network, state, time_limit, mip_gap)
        if start is None or start.result.primal is None:
            return fallback_answer(network, state)
        left = time_limit - (time.perf_counter() - t0)
        scip, _ = minlp_point(network, problem, [start.result.primal], left, node_limit)
        best = best_of([start] if scip is None else [start, scip])
        return best.result.decision(), best.source, best.result

    return control


def best_known_controller(
    network: Network,
    milp_limit: float = 600.0,
    mip_gap: float = 1e-4,
    minlp_limit: float = MINLP_BENCHMARK_LIMIT,
    nlp_limit: float = 240.0,
    node_limit: int | None = None,
) -> EpisodeController:
    """(I): the best of the MILP, the MILP's integers re-timed by the NLP, and SCIP's MINLP from both.

    Each solver has its own limit (a benchmark has no step budget). ``minlp_limit <= 0`` leaves SCIP out: on
    Beijing it does not finish its root within a minute and dies after it (docs/evaluation.md), so a long run
    need not pay for it at every step. The applied result's objective is its cost on the nonlinear index; the
    source is ``best:<candidate>``.
    """

    @timed
    def control(state: MpcState) -> Answer:
        problem, milp, start = _milp(network, state, milp_limit, mip_gap)
        if start is None or start.result.primal is None or milp.integers is None:
            return fallback_answer(network, state)
        cands = [start]
        starts = [start.result.primal]
        nlp = NlpModel(network, problem).solve(milp.integers, start.result.primal, nlp_limit).result
        if nlp.status.feasible and nlp.primal is not None and nlp.objective is not None:
            cands.append(Candidate("milp+nlp", nlp, nlp.objective))
            starts.append(nlp.primal)
        scip = minlp_point(network, problem, starts, minlp_limit, node_limit)[0] if minlp_limit > 0 else None
        if scip is not None:
            cands.append(replace(scip, source="minlp"))  # projected or not: the name of the method that won
        best = best_of(cands)
        return best.result.decision(), f"best:{best.source}", best.result

    return control
