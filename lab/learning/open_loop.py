"""Open-loop ranking of trained runs: each run's plan against the MILP's optimum on the same drawn states.

Why beside Alg. 2 (:mod:`lab.learning.selection`): Alg. 2 scores a run by its nonlinear closed-loop cost
against the linear-index MILP's over a few episodes, and a trajectory that parts from the MILP's can score below
it. Two 20k-label candidates that it ranked first were worse than the bundle on held-out states. What the service
answers on a request starts from the ensemble members' LP-checked plans: the cheapest one with the polish on
(the default), the first feasible one with it off unless its certificate is above the target gap (then the
cheapest again). This ranking scores those plans on the linear index that
the MILP optimises, so a lower score is a better served start.

States are episode starts (:class:`EpisodeSpec`) from their own seed range, ``per_bin`` in each s0 bin, each
once under nominal demand and once under multipliers drawn in the training data's range. Their reference is the
MILP at ``mip_rel_gap`` 1e-4, cached per state so that ranking another grid on the same states does not solve
it again. A plan's gap is taken against the best plan known on the state (the reference's, or a run's when a
time-limited reference stopped above it), so no gap is negative.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from lab.learning.parallel import Executor
from lab.simulation.episode import EpisodeSpec, scenario, seeds_by_bin
from lab.simulation.plant import Plant
from service.errors import EpisodeError
from service.inference.ensemble import runs_ensemble
from service.mpc.heuristics import keep_order
from service.mpc.solve import LpSession, solve_milp
from service.mpc.state import MpcState
from service.network.case import Network
from service.network.demand import draw_scaling
from service.network.loader import load_case

# First state seed: clear of the datasets' seeds (0-1084, 2e6 on), Alg. 2's (1e5 on), the evaluations' (5e5, 6e5 on)
# and the anytime benchmark's (9e5 on).
SEED = 300_000
REFERENCE_GAP = 1e-4  # mip_rel_gap of every open-loop reference (this ranking's and the evaluation's per step)


@dataclass(frozen=True)
class Drawn:
    """A state to score on: its episode seed, its demand (``(1, 1)`` nominal, else a multiplier range), its s0."""

    seed: int
    demand: tuple[float, float]
    s0: int

    def state(self, network: Network, horizon: int) -> MpcState:
        """The plant state at the episode start (a pure function of the fields, so a worker rebuilds it)."""
        spec = EpisodeSpec.draw(network, self.seed)
        lo, hi = self.demand
        scaling = None if (lo, hi) == (1.0, 1.0) else draw_scaling(network, self.seed, lo, hi, "varying")
        realised, _ = scenario(network, spec, scaling=scaling)
        return Plant(network, realised, spec.s0, spec.depot).state(horizon)


def default_bins(network: Network, parts: int = 4) -> list[tuple[int, int]]:
    """The case's start range cut into ``parts`` equal s0 bins (Beijing: 30-65, 65-100, 100-135, 135-170)."""
    lo, hi = network.episodes["start_range"]
    edges = np.linspace(lo, hi, parts + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if a < b]


def draw(
    network: Network,
    per_bin: int,
    demand: tuple[float, float],
    bins: list[tuple[int, int]] | None = None,
    seed: int = SEED,
) -> list[Drawn]:
    """``per_bin`` episode starts in each bin, each under nominal demand and, unless ``demand`` is ``(1, 1)``,
    under varying multipliers in ``demand``."""
    lo, hi = float(demand[0]), float(demand[1])
    demands = [(1.0, 1.0)] + ([(lo, hi)] if (lo, hi) != (1.0, 1.0) else [])
    seeds = seeds_by_bin(network, seed, per_bin, bins or default_bins(network))
    return [Drawn(s, d, EpisodeSpec.draw(network, s).s0) for s in seeds for d in demands]


def reference_job(job: tuple) -> dict:
    """The MILP (1e-4, ``time_limit`` s) of one drawn state: ``(case, drawn, horizon, time_limit)``."""
    case, drawn, horizon, time_limit = job
    net = load_case(case)
    res = solve_milp(net, drawn.state(net, horizon), time_limit, REFERENCE_GAP, threads=1)
    if res.objective is None:
        raise EpisodeError(
            f"open-loop state seed {drawn.seed} demand {drawn.demand}: the MILP found no plan "
            f"({res.status.value}) in {time_limit} s; give it a longer --time-limit"
        )
    return {"status": res.status.value, "objective": res.objective, "bound": res.dual_bound, "mip_gap": res.mip_gap}


def plans_job(job: tuple) -> dict:
    """Every run's LP-checked objective on one drawn state (None: infeasible), and the fallback's:
    ``(case, drawn, horizon, directory, names)``."""
    case, drawn, horizon, directory, names = job
    net = load_case(case)
    state = drawn.state(net, horizon)
    session = LpSession(net, state)
    objectives: list[float | None] = []
    for ints in _ensemble(case, directory, names).predict(state):
        try:
            res = session.solve(ints)
        except ValueError:  # a prediction of the wrong shape: served, that member is skipped
            objectives.append(None)
            continue
        objectives.append(res.objective if res.status.feasible else None)
    fb = session.solve(keep_order(net, horizon))
    return {"objectives": objectives, "fallback": fb.objective if fb.status.feasible else None}


@lru_cache(maxsize=1)
def _ensemble(case: str, directory: str, names: tuple[str, ...]):
    """The runs' weights, loaded once per worker process rather than once per state."""
    return runs_ensemble(load_case(case), Path(directory), list(names))


def _own(gaps: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Each run's gap per state on its own: the fallback's where its plan is infeasible."""
    return np.where(np.isnan(gaps), fallback[None, :], gaps)


def greedy_order(gaps: np.ndarray, fallback: np.ndarray) -> list[int]:
    """The order of runs that lowers, member by member, the mean gap of the cheapest member's plan.

    ``gaps [runs, states]`` is NaN where a run's plan is infeasible, ``fallback [states]`` the fallback's gap.
    Served with the polish on (the default), a state's answer starts from the cheapest LP-checked member (the
    member scan of :mod:`service.control.anytime`), or the fallback when none is feasible; with it off, the
    same member scan runs once the certificate leaves the first feasible member's plan above the target gap. So
    the first run is the best alone, and each next one is the one that
    lowers the cheapest member's mean gap most. Once no run lowers it, the rest follow by their own mean
    (infeasible states at the fallback's gap).
    """
    plans = np.where(np.isnan(gaps), np.inf, gaps)
    own = _own(gaps, fallback).mean(axis=1)
    cheapest, order, left = np.full(gaps.shape[1], np.inf), [], list(range(gaps.shape[0]))
    while left:
        trial = [_or_fallback(np.minimum(cheapest, plans[i]), fallback).mean() for i in left]
        i = left.pop(min(range(len(left)), key=lambda j: (trial[j], own[left[j]], left[j])))
        cheapest = np.minimum(cheapest, plans[i])
        order.append(i)
    return order


def cheapest(gaps: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """The cheapest member's gap per state (the polish's start), the fallback's where no member is feasible."""
    return _or_fallback(np.where(np.isnan(gaps), np.inf, gaps).min(axis=0), fallback)


def first_feasible(gaps: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """The first feasible member's gap per state (the paper's ordered ensemble: the lab's controller, polish and
    certificate off), else the fallback's."""
    feasible = ~np.isnan(gaps)
    first = feasible.argmax(axis=0)
    return np.where(feasible.any(axis=0), gaps[first, np.arange(gaps.shape[1])], fallback)


def _or_fallback(best: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    return np.where(np.isinf(best), fallback, best)


def rank(
    executor: Executor,
    case: str,
    directory: Path,
    names: list[str],
    states: list[Drawn],
    horizon: int,
    time_limit: float,
    size: int,
    reference: Path | None = None,
    progress: bool = True,
) -> dict:
    """Runs in greedy order with their open-loop scores (fractions), and each state with its reference and the
    gaps of the first ``size`` runs' plans: the first feasible (``served_gap``, the paper's ordered ensemble) and
    the cheapest."""
    from tqdm import tqdm

    net = load_case(case)
    cache = json.loads(reference.read_text()) if reference and reference.exists() else {}

    def key(d: Drawn) -> str:  # the reference depends on the case, the state and the MILP's settings only
        return json.dumps(["open-loop", net.digest, d.seed, list(d.demand), horizon, time_limit, REFERENCE_GAP])

    refs = {i: cache[key(d)] for i, d in enumerate(states) if key(d) in cache}
    todo = [i for i in range(len(states)) if i not in refs]
    bar = tqdm(total=len(todo) + len(states), desc="open-loop states", unit="job", disable=not progress)
    for j, r in executor.run(reference_job, [(case, states[i], horizon, time_limit) for i in todo]):
        refs[todo[j]] = cache[key(states[todo[j]])] = r
        if reference:
            reference.parent.mkdir(parents=True, exist_ok=True)
            reference.write_text(json.dumps(cache))
        bar.update(1)
    plans: dict[int, dict] = {}
    for i, r in executor.run(plans_job, [(case, d, horizon, str(directory), tuple(names)) for d in states]):
        plans[i] = r
        bar.update(1)
    bar.close()
    obj = np.array([[np.nan if o is None else o for o in plans[s]["objectives"]] for s in range(len(states))]).T
    fb = np.array([np.nan if plans[s]["fallback"] is None else plans[s]["fallback"] for s in range(len(states))])
    ref = np.array([refs[s]["objective"] for s in range(len(states))])
    best = np.fmin(ref, np.nanmin(np.vstack([obj, fb[None, :]]), axis=0))
    gaps, fb_gap = (obj - best) / np.abs(best), (fb - best) / np.abs(best)
    fb_gap = np.nan_to_num(fb_gap, nan=1.0)  # no plan at all: the state counts as a 100 % gap
    order = greedy_order(gaps, fb_gap)
    kept = gaps[order[:size]]
    served, best_member = first_feasible(kept, fb_gap), cheapest(kept, fb_gap)
    own = _own(gaps, fb_gap)
    ranked = [
        {
            "name": names[i],
            "mean_gap": float(own[i].mean()),
            "max_gap": float(own[i].max()),
            "feasible_before_fallback": float((~np.isnan(gaps[i])).mean()),
        }
        for i in order
    ]
    return {
        "ranked": ranked,
        "served": {
            "mean_gap": float(served.mean()),
            "max_gap": float(served.max()),
            "cheapest_mean_gap": float(best_member.mean()),
            "cheapest_max_gap": float(best_member.max()),
        },
        "states": [
            {
                "seed": d.seed,
                "demand": list(d.demand),
                "s0": d.s0,
                "reference": refs[s],
                "best_known": float(best[s]),
                "served_gap": float(served[s]),
                "cheapest_gap": float(best_member[s]),
            }
            for s, d in enumerate(states)
        ],
    }
