"""Ensemble selection: rank trained runs (paper Alg. 2: by closed-loop gap to the MILP, or by open-loop gap,
:mod:`lab.learning.open_loop`) and write the best.

Each run is scored through the served controller (:func:`lab.simulation.closed_loop.closed_loop_controller`)
so selection measures exactly what serving does; this module may import ``control`` (``control`` never
imports ``learning``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from lab.learning import open_loop
from lab.learning.fit_distribution import fit_from_data
from lab.learning.parallel import Executor, LocalExecutor
from lab.simulation.closed_loop import closed_loop_controller
from lab.simulation.episode import EpisodeSpec, episode, milp_controller
from service.control.config import ControlConfig
from service.errors import ArgumentError, EpisodeError
from service.inference.ensemble import runs_ensemble
from service.inference.manifest import write_models
from service.network.loader import load_case


def closed_loop_job(job: tuple) -> dict:
    """Closed-loop costs on ``seeds``: ``("milp", case, ...)`` or ``("runs", case, ..., directory, names)``."""
    kind, case, seeds, steps, horizon, time_limit, mip_gap, *rest = job
    net = load_case(case)
    if kind == "milp":
        controller = milp_controller(net, time_limit, mip_gap, threads=1)
    else:
        directory, names = rest
        config = ControlConfig.offline(budget_s=time_limit, milp_s=time_limit)
        controller = closed_loop_controller(net, runs_ensemble(net, Path(directory), list(names)), config)
    costs, learned, total, seconds = [], 0, 0, 0.0
    for seed in seeds:
        ep = episode(net, controller, EpisodeSpec.draw(net, seed), steps, horizon)
        if ep.stopped is not None:  # a shorter episode would score a lower cost: selection needs whole ones
            raise EpisodeError(f"{kind} episode {seed} stopped: {ep.stopped.status}: {ep.stopped.reason}")
        costs.append(ep.cost)
        learned += sum((s.outcome.source or "").startswith("network") for s in ep.steps)
        total += len(ep.steps)
        seconds += sum(s.outcome.time for s in ep.steps)
    return {
        "costs": costs,
        "steps": total,
        "feasible_before_fallback": learned / max(total, 1),
        "seconds_per_step": seconds / max(total, 1),
    }


def gaps(costs: list[float], reference: list[float]) -> np.ndarray:
    """Relative closed-loop cost above the MILP per episode."""
    c, r = np.asarray(costs), np.asarray(reference)
    return (c - r) / np.maximum(np.abs(r), 1e-9)


CRITERIA = ("closed-loop", "open-loop")


def select(
    networks: Path,
    out: Path,
    episodes: int = 10,
    size: int = 15,
    seed: int = 100_000,
    steps: int = 30,
    test_episodes: int = 0,
    time_limit: float = 240.0,
    mip_gap: float = 1e-3,
    executor: Executor | None = None,
    progress: bool = True,
    reference: Path | None = None,
    criterion: str = "closed-loop",
    states: int = 5,
    bins: list[tuple[int, int]] | None = None,
) -> dict:
    """Rank every trained run and write the best ``size`` in rank order.

    ``criterion="closed-loop"`` (Alg. 2) ranks by mean closed-loop gap to the MILP on selection episodes with
    seeds ``seed ..`` (not the dataset's). ``"open-loop"`` ranks by the served plan's gap to the MILP on
    ``states`` episode starts per s0 bin (:mod:`lab.learning.open_loop`; ``time_limit`` is its reference's
    limit). Either way ``test_episodes`` more episodes, after the selection episodes, score the selected
    ensemble as a whole in closed loop on held-out episodes. ``reference`` is a JSON file that keeps the MILP's
    results per episode (and per open-loop state), so that selecting a second ensemble (e.g. on the full state)
    on the same episodes does not solve the same MILPs again.
    """
    if criterion not in CRITERIA:
        raise ArgumentError(f"criterion: bad value {criterion!r} (expected one of {CRITERIA})")
    networks, out = Path(networks), Path(out)
    info = json.loads((networks / "prepared.json").read_text())
    names = sorted(p.name for p in (networks / "runs").iterdir() if (p / "config.json").exists())
    if not names:
        raise ArgumentError(f"{networks}/runs: no trained networks; run `python -m lab train` first")
    case, horizon = info["case"], info["horizon"]
    net = load_case(case)
    # Fitted first, so that data that moved fail now and not after hours of ranking; the dataset paths are
    # relative to where `resched train` ran, as it recorded them.
    distribution = fit_from_data(info, Path.cwd()).to_json()
    sel_seeds = list(range(seed, seed + episodes))
    test_seeds = list(range(seed + episodes, seed + episodes + test_episodes))
    common = (steps, horizon, time_limit, mip_gap)
    executor = executor or LocalExecutor(1)
    if criterion == "open-loop":
        drawn = open_loop.draw(net, states, demand_range(info), bins)
        r = open_loop.rank(executor, case, networks, names, drawn, horizon, time_limit, size, reference, progress)
        chosen = [(s["mean_gap"], s["name"], s) for s in r["ranked"]][:size]
        record = {"criterion": criterion, "states": r["states"], "served": r["served"], "ranked": r["ranked"]}
    else:
        methods = [("milp",)] + [("runs", str(networks), (n,)) for n in names]
        milp, *results = _closed_loop(
            executor, case, methods, sel_seeds, common, progress, "closed-loop tests", reference
        )
        scored = []
        for name, r in zip(names, results):
            g = gaps(r["costs"], milp["costs"])
            scored.append(
                (
                    float(g.mean()),
                    name,
                    {
                        "mean_gap": float(g.mean()),
                        "max_gap": float(g.max()),
                        "feasible_before_fallback": r["feasible_before_fallback"],
                        "seconds_per_step": r["seconds_per_step"],
                    },
                )
            )
        scored.sort(key=lambda t: (t[0], t[1]))
        chosen = scored[:size]
        record = {
            "criterion": criterion,
            "episodes": episodes,
            "seeds": [seed, seed + episodes - 1],
            "steps": steps,
            "milp_costs": milp["costs"],
            "ranked": [{"name": n, **s} for _, n, s in scored],
        }
    held_out = None
    if test_seeds:
        chosen_names = tuple(n for _, n, _ in chosen)
        ref, ens = _closed_loop(
            executor,
            case,
            [("milp",), ("runs", str(networks), chosen_names)],
            test_seeds,
            common,
            progress,
            "held-out test",
            reference,
        )
        g = gaps(ens["costs"], ref["costs"])
        held_out = {
            "episodes": len(test_seeds),
            "seeds": [test_seeds[0], test_seeds[-1]],
            "steps": ens["steps"],
            "mean_gap": float(g.mean()),
            "max_gap": float(g.max()),
            "feasible_before_fallback": ens["feasible_before_fallback"],
            "seconds_per_step": ens["seconds_per_step"],
            "milp_seconds_per_step": ref["seconds_per_step"],
        }
    return write_models(out, networks, info, chosen, record, held_out, net, distribution)


def demand_range(info: dict) -> tuple[float, float]:
    """The multipliers the training data spans (``(1, 1)``: nominal demand only, or a preparation before the
    dataset recorded its demand)."""
    ranges = [d["range"] for d in info.get("dataset", {}).get("demand", [])] or [[1.0, 1.0]]
    return float(min(r[0] for r in ranges)), float(max(r[1] for r in ranges))


def _closed_loop(
    executor: Executor,
    case: str,
    methods: list[tuple],
    seeds: list[int],
    common: tuple,
    progress: bool,
    desc: str,
    reference: Path | None = None,
) -> list[dict]:
    """Every method on every seed, one job per (method, episode) so the slow MILP spreads over the workers."""
    from tqdm import tqdm

    jobs = [(m[0], case, [s], *common, *m[1:]) for m in methods for s in seeds]
    cache = json.loads(reference.read_text()) if reference and reference.exists() else {}
    digest = load_case(case).digest

    def key(job: tuple) -> str:  # the MILP's result depends on the case, the episode and the settings only
        return json.dumps([digest, job[2][0], *common])

    got = {i: cache[key(j)] for i, j in enumerate(jobs) if j[0] == "milp" and key(j) in cache}
    todo = [i for i in range(len(jobs)) if i not in got]
    bar = tqdm(total=len(todo), desc=desc, unit="ep", disable=not progress)
    for i, r in executor.run(closed_loop_job, [jobs[i] for i in todo]):
        got[todo[i]] = r
        if reference and jobs[todo[i]][0] == "milp":
            cache[key(jobs[todo[i]])] = r
            reference.parent.mkdir(parents=True, exist_ok=True)
            reference.write_text(json.dumps(cache))
        bar.update(1)
    bar.close()
    out = []
    for j in range(len(methods)):
        rs = [got[j * len(seeds) + e] for e in range(len(seeds))]
        steps = sum(r["steps"] for r in rs)
        out.append(
            {
                "costs": [r["costs"][0] for r in rs],
                "steps": steps,
                "feasible_before_fallback": sum(r["feasible_before_fallback"] * r["steps"] for r in rs) / max(steps, 1),
                "seconds_per_step": sum(r["seconds_per_step"] * r["steps"] for r in rs) / max(steps, 1),
            }
        )
    return out
