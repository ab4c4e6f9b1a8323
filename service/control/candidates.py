"""Integer plans built from the state's own demand, for the controller's scan beside the networks' plans.

Why: a network trained on one demand profile proposes what it saw. In the early morning at half the nominal
demand the ensemble's plans were one unit on every train, 2.3 times the optimum, while two units on every train
(which no network proposed) was within 14 % of it (issue 30). These plans do not depend on the networks being
right; the LP checks them like any other and the cheapest feasible plan starts the descent.

Pure functions of the state's arrays. Axes: ``load[line][f]`` over the free services ``f = k - 2`` of platform
0 (``K = horizon - 2``); a free run ``f`` serves platform ``p`` as local service ``k = f + 2 + window_shift[p]``
(docs/model.md (20)), inside the window while ``k <= N - 1``. Demand is sectional (docs/model.md (21)): what a
run boards at ``p`` is what it carries on the section leaving ``p``, so a run's load is the largest of those.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from service.control.fallback import shifted_plan
from service.control.outcome import PLANNED_ORDER
from service.mpc.heuristics import keep_order, planned_order
from service.mpc.state import HISTORY, Integers, MpcState
from service.network.case import Network

#: Multiples of the forecast load the "fewest units" plans carry. Below 1 some passengers wait one more
#: interval, which the index prices below a unit's energy at light demand; above 1 covers transfers and the
#: Poisson spread of the realised demand the forecast does not show.
LOAD_FACTORS = (0.75, 1.0, 1.25)
PREVIOUS = "shift"  # the name of the stream's shifted previous plan among them


@dataclass(frozen=True)
class Candidate:
    """A plan and the name the answer's source gives it (``demand:load@1``, ``demand:line``, ``uniform:2``)."""

    name: str
    integers: Integers


def fewest_units(network: Network, state: MpcState, factor: float = 1.0, tail: bool = False) -> tuple[np.ndarray, ...]:
    """Per line, the fewest units ``[K]`` of each free run that carry ``factor`` times the queue it meets, by a
    queue simulation per platform over the window: each platform starts with what the history services left
    (``waiting + rates[1] * T - boarded``), gains ``rates[p, k] * T`` per interval, and each run boards up to its
    capacity (runs already under way with their history composition). A run's units are the most any of its
    platforms needs, within the case's range.

    With ``tail`` a run near the end of the window takes the fewest units: passengers it leaves behind wait at
    most the intervals left in the window, and once those cost less than a unit's energy on the line
    (``r * C * w1 * T * (1 + w3) < w2 * E``, docs/model.md (27)) carrying them does not pay."""
    ops, cost, T, N = network.operations, network.cost, network.timetable.interval, state.horizon
    C, K = ops.unit_capacity, N - HISTORY
    out = []
    for ln, ls in zip(network.lines, state.lines):
        rates = np.asarray(ls.rates, float)  # [P, N+1]
        shift = np.asarray(ln.window_shift, int)  # [P]
        demand = np.asarray(ln.has_demand, bool)
        P = len(shift)
        queue = np.maximum(0.0, np.asarray(ls.waiting, float) + rates[:, 1] * T - np.asarray(ls.boarded, float).sum(1))
        under_way = np.asarray(ls.units, float)[:, -1] * C  # capacity of runs that left platform 0 before the window
        for p in range(P):
            for k in range(HISTORY, min(HISTORY + shift[p], N)):
                queue[p] = max(0.0, queue[p] + rates[p, k] * T - under_way[p])
        pays = C * cost.w1 * T * (1 + cost.w3) / max(cost.w2 * float(np.sum(ln.energy)), 1e-9)  # per interval left
        units = np.full(K, ops.units_min, dtype=int)
        for f in range(K):
            at = f + HISTORY + shift  # [P] local service of run f at each platform
            inside = (at <= N - 1) & demand
            want = np.where(inside, queue + rates[np.arange(P), np.minimum(at, N)] * T, 0.0)
            if not tail or (K - f) * pays >= 1.0:
                units[f] = int(np.clip(np.ceil(factor * want.max() / C - 1e-9), ops.units_min, ops.units_max))
            queue = np.where(inside, want - np.minimum(want, units[f] * C), queue)
        out.append(units)
    return tuple(out)


def line_units(network: Network, state: MpcState) -> tuple[np.ndarray, ...]:
    """One composition per line ``[K]``: the fewest units on every free run whose capacity over the window carries
    the busiest platform's queue and forecast arrivals."""
    ops, T, N = network.operations, network.timetable.interval, state.horizon
    out = []
    for ln, ls in zip(network.lines, state.lines):
        rates = np.asarray(ls.rates, float)
        shift = np.asarray(ln.window_shift, int)
        free = np.maximum(N - HISTORY - shift, 1)  # free runs that serve platform p inside the window
        total = np.asarray(ls.waiting, float) + rates[:, 1:N].sum(1) * T - np.asarray(ls.boarded, float).sum(1)
        need = np.where(np.asarray(ln.has_demand, bool), total / free, 0.0).max() / ops.unit_capacity
        out.append(np.full(N - HISTORY, int(np.clip(np.ceil(need - 1e-9), ops.units_min, ops.units_max))))
    return tuple(out)


def with_planned_order(network: Network, units: tuple[np.ndarray, ...]) -> Integers:
    """``units`` per line with the planned train order (docs/model.md (39)): valid order rows by construction."""
    order = tuple(np.tile(planned_order(network, m), (len(u), 1)) for m, u in enumerate(units))
    return Integers(tuple(np.asarray(u, int) for u in units), order)


def demand_candidates(network: Network, state: MpcState, uniform: bool = True) -> list[Candidate]:
    """The plans built from ``state``'s forecast, distinct, cheapest to check first:

    - ``demand:load@x``: per run the fewest units that carry ``x`` times its load (:data:`LOAD_FACTORS`);
    - ``demand:line``: one composition per line, the fewest units that carry the line's median run load;
    - ``uniform:u`` (with ``uniform``): ``u`` units on every train, ``u`` over the case's range.

    Every plan keeps the integer rules (range, FIFO order); the depot inventory and the timings are the LP's to
    check (a plan of many units can be infeasible where the depot is low)."""
    ops = network.operations
    found: list[Candidate] = []
    for x in LOAD_FACTORS:
        found.append(Candidate(f"demand:load@{x:g}", with_planned_order(network, fewest_units(network, state, x))))
    found.append(Candidate("demand:line", with_planned_order(network, line_units(network, state))))
    if uniform:
        found += [
            Candidate(f"uniform:{u}", keep_order(network, state.horizon, u))
            for u in range(ops.units_min, ops.units_max + 1)
        ]
    return _distinct(found)


def own_plans(network: Network, state: MpcState, previous: tuple[int, Integers] | None) -> list[Candidate]:
    """The plans the controller's scan checks beside the networks' (cheapest first to none): the stream's shifted
    previous plan ``shift`` when ``previous`` (``(s0, integers)`` answered before) is for the state before, or
    the same plan for this state again (a retry), then :func:`demand_candidates`."""
    own: list[Candidate] = []
    if previous is not None and previous[0] == state.s0 - 1:
        own.append(Candidate(PREVIOUS, shifted_plan(network, previous[1], state.horizon)))
    elif previous is not None and previous[0] == state.s0:
        own.append(Candidate(PREVIOUS, previous[1]))
    return own + demand_candidates(network, state)


def in_planned_order(network: Network, members: list[tuple[int, Integers]]) -> list[tuple[int, Integers]]:
    """Each ``(rank, plan)``'s compositions in the planned train order, leaving out the plans already in it (their
    LP would be solved twice)."""
    planned = ((r, with_planned_order(network, plan.units), plan) for r, plan in members)
    return [(r, p) for r, p, plan in planned if not same_plan(p, plan)]


def member_plans(network: Network, members: list[Integers], tried: int, reordered: int) -> list[tuple[int, Candidate]]:
    """The members' plans a scan checks after the winner, with their ranks, in rank order and distinct: each
    member's own plan from rank ``tried`` on (``network:<r>``), and each member's compositions in the planned train
    order from rank ``reordered`` on (``network:<r>+planned_order``), but where that is the member's own plan.

    Why the planned order for every member, not only when no member's plan is feasible: a member's units are
    better than its return pattern. On the 48 states of ``bench.robust`` each of the 12 members' units in the
    planned order were feasible, where 40 % of their own plans were not, and never dearer than their own plan by
    more than 0.003 % of the optimum. The cheapest of all 24 was the ensemble's best plan in 15 of the 24 cells
    (mean within 0.5 %, max within 3 %), the first feasible member in 12."""
    planned = dict(in_planned_order(network, list(enumerate(members))[reordered:]))
    found: list[tuple[int, Candidate]] = []
    for r, plan in enumerate(members):
        if r >= tried:
            found.append((r, Candidate(f"network:{r}", plan)))
        if r in planned:
            found.append((r, Candidate(f"network:{r}{PLANNED_ORDER}", planned[r])))
    rank = {c.name: r for r, c in found}
    return [(rank[c.name], c) for c in _distinct([c for _, c in found])]


def _distinct(candidates: list[Candidate]) -> list[Candidate]:
    """The first of each set of equal plans (at light demand several rules give one unit on every train)."""
    out: list[Candidate] = []
    for c in candidates:
        if not any(same_plan(c.integers, o.integers) for o in out):
            out.append(c)
    return out


def same_plan(a: Integers, b: Integers) -> bool:
    """Whether two plans have equal compositions and order rows."""
    return all(np.array_equal(x, y) for x, y in zip(a.units + a.order, b.units + b.order))
