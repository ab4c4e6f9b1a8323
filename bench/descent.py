"""Descent benchmark: how far the descent takes a plan that is far off everywhere, single moves against block moves,
and what the served controller answers on the same states (issue 30).

Run (the reference MILPs take minutes each; cached, so a rerun only measures)::

    nice -n 10 .venv/bin/python -m bench.descent > /tmp/descent.log 2>&1 &

States: Beijing plant states of held-out episode seeds (900000+, as ``bench.anytime``) at a given window start and a
constant demand multiplier on every line: the early morning (s0 34-36) at half the nominal demand, where the
networks' plans cost 2.3 times the optimum, and nominal ones. For each state:

- a reference MILP (mip_rel_gap 1e-4, ``--reference-limit`` s), cached in ``bench/results/descent-reference.json``;
- the descent from ``uniform:1`` (one unit on every train) and from the cheapest demand-built plan
  (:mod:`service.control.candidates`), with single moves only (``sizes=()``: one train's units, one return, one
  unit moved to the next train) and with block moves (:data:`service.mpc.descent.BLOCK_SIZES`), for at most
  ``--lps`` LP solves each (counted, not timed): the LPs and the seconds until the plan is within 1 % of the
  reference, and where it ends;
- the served controller (bundled ensemble, default settings, a fresh controller per state): gap to the reference,
  certified gap, source, latency and why the polish went on past its cap, if it did.

Writes ``bench/results/descent.json``. LP counts are the figure to compare on a shared machine; seconds depend on
the load.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from bench.anytime import digest, load, save
from lab.simulation.episode import EpisodeSpec, scenario
from lab.simulation.plant import Plant
from service.control.candidates import demand_candidates
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.registry import load_predictor
from service.mpc.descent import BLOCK_SIZES, descend
from service.mpc.solve import LpSession, solve_milp
from service.mpc.state import MpcState
from service.network.case import Network
from service.network.demand import DemandScaling
from service.network.loader import load_case

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
#: (name, episode seed, window start, demand multiplier on every line)
STATES = (
    ("early-34-x0.5", 900000, 34, 0.5),
    ("early-35-x0.5", 900001, 35, 0.5),
    ("early-36-x0.5", 900002, 36, 0.5),
    ("early-34-x1", 900000, 34, 1.0),
    ("midday-109-x1", 7, None, 1.0),
)
WITHIN_PCT = 1.0


def make_state(net: Network, seed: int, s0: int | None, factor: float, horizon: int = 40) -> MpcState:
    spec = EpisodeSpec.draw(net, seed)
    if s0 is not None:
        spec = EpisodeSpec(seed, s0, spec.depot)
    realised, _ = scenario(net, spec, scaling=DemandScaling(np.full((len(net.lines), 1), factor), 40))
    return Plant(net, realised, spec.s0, spec.depot).state(horizon)


def reference(net: Network, name: str, state: MpcState, path: Path, time_limit: float) -> float:
    cache = load(path)
    key = digest(state)
    if cache.get(name, {}).get("digest") != key:
        t = time.perf_counter()
        res = solve_milp(net, state, time_limit=time_limit, mip_rel_gap=1e-4)
        cache[name] = {
            "digest": key,
            "objective": res.objective,
            "bound": res.dual_bound,
            "status": res.status.value,
            "time_s": time.perf_counter() - t,
        }
        save(path, cache)
    return float(cache[name]["objective"])


def run_descent(
    net: Network, state: MpcState, start_name: str, sizes: tuple[int, ...], lps: int, optimum: float
) -> dict:
    """The descent from ``start_name`` on a fresh LP session for at most ``lps`` LP solves (its clock counts them,
    so the figure does not depend on the machine's load), with every LP's objective and wall time recorded."""
    session = LpSession(net, state)
    plan = next(c.integers for c in demand_candidates(net, state) if c.name == start_name)
    start = session.solve(plan)
    solve, trace = session.model.solve_fixed, []
    t0 = time.perf_counter()

    def recorded(ints, time_limit=240.0):
        res = solve(ints, time_limit)
        trace.append((np.inf if res.objective is None else res.objective, time.perf_counter() - t0))
        return res

    session.model.solve_fixed = recorded
    out = descend(session.model, net, start, until=lps, clock=lambda: len(trace), sizes=sizes)
    best = np.minimum.accumulate([start.objective] + [o for o, _ in trace])
    within = np.flatnonzero(best <= optimum * (1 + WITHIN_PCT / 100))
    reached = int(within[0]) if len(within) else None
    return {
        "start": start_name,
        "sizes": list(sizes),
        "start_gap_pct": gap(start.objective, optimum),
        "end_gap_pct": gap(out.result.objective, optimum),
        "moves": out.moves,
        "block_moves": out.blocks,
        "lps": out.solves,
        "seconds": time.perf_counter() - t0,
        "lps_per_s": out.solves / (time.perf_counter() - t0),
        "lps_to_1pct": reached,
        "seconds_to_1pct": None if reached is None else (0.0 if reached == 0 else trace[reached - 1][1]),
    }


def served(net: Network, predictor, state: MpcState, optimum: float) -> dict:
    """One answer of a fresh controller (no basis or plan of another state) with the service's default settings;
    the networks are warmed by one inference first, as the service warms up at start-up."""
    predictor.predict(state)
    ctl = Controller(net, predictor, ControlConfig.served())
    t = time.perf_counter()
    res = ctl.decide(state)
    latency = time.perf_counter() - t
    ctl.close()
    q, p = res.quality, res.polish
    network = min(
        (a.objective for a in res.attempts if a.source.startswith("network:") and a.objective is not None), default=None
    )
    return {
        "source": res.source,
        "gap_pct": gap(res.objective, optimum),
        "network_gap_pct": gap(network, optimum),
        "certified_gap_pct": q and q.certified_gap_pct,
        "latency_s": latency,
        "polish": p and p.outcome.value,
        "polish_time_s": p and p.time_s,
        "descent_moves": p and p.descent_moves,
        "extended": p and p.extended,
        "attempts": [[a.source, a.status, round(a.time, 3), a.objective] for a in res.attempts],
    }


def gap(objective: float | None, optimum: float) -> float | None:
    return None if objective is None else (objective / optimum - 1) * 100


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--lps",
        type=int,
        default=150,
        help="LP solves per descent (a warm LP is about 20 ms on a quiet "
        "machine: 150 are about 3 s, less than the 5 s polish cap)",
    )
    ap.add_argument("--reference-limit", type=float, default=300.0)
    ap.add_argument("--states", default=",".join(s[0] for s in STATES))
    ap.add_argument("--no-served", action="store_true", help="skip the served controller")
    ap.add_argument("--out", type=Path, default=RESULTS / "descent.json")
    args = ap.parse_args()
    net = load_case("beijing")
    predictor = None if args.no_served else load_predictor(REPO / "models", net)
    rows = []
    for name, seed, s0, factor in (s for s in STATES if s[0] in args.states.split(",")):
        state = make_state(net, seed, s0, factor)
        optimum = reference(net, name, state, RESULTS / "descent-reference.json", args.reference_limit)
        cands = demand_candidates(net, state)
        session = LpSession(net, state)
        costs = {c.name: session.solve(c.integers).objective for c in cands}
        best = min((k for k, v in costs.items() if v is not None), key=lambda k: costs[k])
        row = {
            "state": name,
            "seed": seed,
            "s0": state.s0,
            "demand": factor,
            "reference": optimum,
            "candidates_gap_pct": {k: gap(v, optimum) for k, v in costs.items()},
            "descents": [],
        }
        for start in dict.fromkeys(["uniform:1", best]):
            for sizes in ((), BLOCK_SIZES):
                row["descents"].append(run_descent(net, state, start, sizes, args.lps, optimum))
                print(name, json.dumps(row["descents"][-1]), flush=True)
        if predictor is not None:
            row["served"] = served(net, predictor, state, optimum)
            print(name, "served", json.dumps(row["served"]), flush=True)
        rows.append(row)
    args.out.write_text(
        json.dumps({"machine": f"{platform.machine()} {platform.node()}", "lps": args.lps, "rows": rows}, indent=1)
        + "\n"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
