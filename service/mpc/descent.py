"""A local search over a plan's integers, one unit or one return at a time, ranked by the fixed LP's duals.

Why: the learned plan is often a few compositions away from the optimum. On late-afternoon Beijing states the
MILP polish spends its seconds in root cuts and finds nothing cheaper, while single changes of one train's
units (the optimum alternates 1 and 2 units where a network predicts blocks) close most of the gap: on the
two worst states of the anytime benchmark, 0.73 % -> 0.14 % and 1.02 % -> 0.04 % above the optimum in 3.5 s.

Ranking. With the integers fixed, the LP's optimum ``V(v)`` is a convex function of the fixed values ``v`` (an
LP's value is convex in its right-hand side), and the reduced costs ``g`` of the fixed columns are a
subgradient of it. So a move ``v -> v + d`` costs at least ``g . d``: only moves with ``g . d < 0`` can be
cheaper, and the most negative are tried first. A move is kept when its LP is feasible and cheaper (first
improvement), then the duals are read again at the new plan. The search stops at a local optimum or at its
deadline, and it can only return a plan at least as cheap as its start.

Moves, per line and free service: the composition ``units +- 1`` within the case's range, and the number of
return candidates taken ``+- 1``; order rows are repaired by the FIFO rule (:func:`service.mpc.state.fifo`),
so every candidate satisfies the rules that presolve assumes.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from service.mpc.highs import HighsModel
from service.mpc.results import MpcResult
from service.mpc.state import Integers, fifo
from service.network.case import Network

IMPROVEMENT = 1e-9  # relative decrease that counts as cheaper (below it, LP noise could cycle)


@dataclass(frozen=True)
class Descent:
    """The cheapest plan found (the start's when nothing was cheaper), the moves kept and the LPs solved."""

    result: MpcResult
    moves: int
    solves: int


def moves(network: Network, integers: Integers) -> Iterator[tuple[int, Integers]]:
    """Every plan one move away from ``integers``, with the line it changes (each valid by the FIFO rule)."""
    ops = network.operations
    for m, ln in enumerate(network.lines):
        units, order = np.asarray(integers.units[m]), np.asarray(integers.order[m])
        taken = order.sum(axis=1)
        for f in range(len(units)):
            for d in (-1, 1):
                if ops.units_min <= units[f] + d <= ops.units_max:
                    u = units.copy()
                    u[f] += d
                    yield m, _with_line(integers, m, u, order)
                k = taken[f] + d
                if 0 <= k <= order.shape[1]:
                    o = order.copy()
                    o[f] = np.arange(order.shape[1]) < k
                    o = fifo(ln.return_lag, o)
                    if not np.array_equal(o, order):
                        yield m, _with_line(integers, m, units, o)


def _with_line(integers: Integers, m: int, units: np.ndarray, order: np.ndarray) -> Integers:
    return Integers(units=integers.units[:m] + (units,) + integers.units[m + 1:],
                    order=integers.order[:m] + (order,) + integers.order[m + 1:])


def certified_limit(bound: float | None, rel_gap: float, abs_gap: float = 0.0) -> float:
    """The largest (positive) objective that the lower bound ``bound`` certifies within ``rel_gap`` of itself
    (``(objective - bound) / objective <= rel_gap``) or within ``abs_gap`` objective units: the descent's stop
    for a caller whose stopping rule is that gap. -inf without a finite bound."""
    if bound is None or not np.isfinite(bound):
        return -np.inf
    if rel_gap >= 1:  # every positive objective passes the relative rule over a bound >= 0
        return np.inf if bound >= 0 else bound + abs_gap
    return max(bound / (1.0 - rel_gap) if bound > 0 else -np.inf, bound + abs_gap)


def descend(model: HighsModel, network: Network, start: MpcResult, until: float,
            clock: Callable[[], float] = time.perf_counter, good_enough: float = -np.inf) -> Descent:
    """First-improvement descent from ``start`` (a feasible fixed-LP result of ``model``'s problem) until the
    clock passes ``until`` or the objective is at most ``good_enough`` (a plan the caller can already prove
    close enough to the optimum). ``model`` is left in LP mode at some plan of the search: re-solve before
    reusing its basis."""
    if start.integers is None or start.objective is None or clock() >= until or start.objective <= good_enough:
        return Descent(start, 0, 0)
    cur = model.solve_fixed(start.integers, max(until - clock(), 1e-3))  # its duals: the model held another plan
    solves, kept = 1, 0
    if not cur.status.feasible or cur.objective is None:
        return Descent(start, 0, solves)
    plan, objective = start.integers, cur.objective
    layout = model.problem.layout
    while clock() < until and objective > good_enough:
        g = model.reduced_costs()
        ranked: list[tuple[float, int, Integers]] = []
        for m, cand in moves(network, plan):
            lay = layout[m]
            du = np.asarray(cand.units[m], float) - np.asarray(plan.units[m], float)
            do = (np.asarray(cand.order[m], float) - np.asarray(plan.order[m], float)).ravel()
            estimate = float(g[lay.units] @ du + g[lay.order.ravel()] @ do)
            if estimate < -IMPROVEMENT * abs(objective):
                ranked.append((estimate, len(ranked), cand))
        ranked.sort(key=lambda t: (t[0], t[1]))
        better = None
        for _, _, cand in ranked:
            if clock() >= until:
                break
            res = model.solve_fixed(cand, max(until - clock(), 1e-3))
            solves += 1
            if res.status.feasible and res.objective is not None and \
                    res.objective < objective - IMPROVEMENT * abs(objective):
                better = (res, cand, res.objective)
                break
        if better is None:
            break
        (cur, plan, objective), kept = better, kept + 1  # the model's last solve is this plan: its duals rank next
    return Descent(cur, kept, solves) if kept and objective < start.objective else Descent(start, 0, solves)
