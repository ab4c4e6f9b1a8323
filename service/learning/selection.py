"""Ensemble selection (paper Alg. 2): rank trained runs by closed-loop gap to the MILP and write the best.

Each run is scored through the served controller (:func:`service.control.closed_loop.closed_loop_controller`)
so selection measures exactly what serving does; this module may import ``control`` (``control`` never
imports ``learning``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from service.control.closed_loop import closed_loop_controller
from service.control.controller import ControlConfig
from service.errors import EpisodeError
from service.learning.ensemble import Ensemble, policy
from service.learning.manifest import write_models
from service.learning.parallel import Executor, LocalExecutor
from service.mpc.episode import EpisodeSpec, episode, milp_controller
from service.network.case import Network
from service.network.loader import load_case


def runs_ensemble(network: Network, directory: Path, names: list[str]) -> Ensemble:
    """An in-memory ensemble of trained runs (for closed-loop tests before ``models/`` exists)."""
    info = json.loads((directory / "prepared.json").read_text())
    models = []
    for name in names:
        cfg = json.loads((directory / "runs" / name / "config.json").read_text())
        models.append(policy(cfg["model"], directory / "runs" / name / "weights.pt"))
    manifest = {"version": f"runs:{'+'.join(names)}", "horizon": info["horizon"], "reduction": info["reduction"],
                "state": info.get("state", "reduced"),
                "normaliser": info["normaliser"]}
    return Ensemble(network, manifest, models)


def closed_loop_job(job: tuple) -> dict:
    """Closed-loop costs on ``seeds``: ``("milp", case, ...)`` or ``("runs", case, ..., directory, names)``."""
    kind, case, seeds, steps, horizon, time_limit, mip_gap, *rest = job
    net = load_case(case)
    if kind == "milp":
        controller = milp_controller(net, time_limit, mip_gap, threads=1)
    else:
        directory, names = rest
        config = ControlConfig(budget_s=time_limit, milp_s=time_limit)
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
    return {"costs": costs, "steps": total, "feasible_before_fallback": learned / max(total, 1),
            "seconds_per_step": seconds / max(total, 1)}


def gaps(costs: list[float], reference: list[float]) -> np.ndarray:
    """Relative closed-loop cost above the MILP per episode."""
    c, r = np.asarray(costs), np.asarray(reference)
    return (c - r) / np.maximum(np.abs(r), 1e-9)


def select(networks: Path, out: Path, episodes: int = 10, size: int = 15, seed: int = 100_000,
           steps: int = 30, test_episodes: int = 0, time_limit: float = 240.0, mip_gap: float = 1e-3,
           executor: Executor | None = None, progress: bool = True, reference: Path | None = None) -> dict:
    """Rank every trained run by mean closed-loop gap to the MILP on the same episodes; write the best ``size``.

    Selection episodes use seeds ``seed ..`` (not the dataset's); ``test_episodes`` more, after them, score
    the selected ensemble as a whole on held-out episodes. ``reference`` is a JSON file that keeps the MILP's
    closed-loop results per episode, so that selecting a second ensemble (e.g. on the full state) on the same
    episodes does not solve the same MILPs again.
    """
    networks, out = Path(networks), Path(out)
    info = json.loads((networks / "prepared.json").read_text())
    names = sorted(p.name for p in (networks / "runs").iterdir() if (p / "config.json").exists())
    if not names:
        raise ValueError(f"{networks}/runs: no trained networks; run `resched train` first")
    case, horizon = info["case"], info["horizon"]
    net = load_case(case)
    sel_seeds = list(range(seed, seed + episodes))
    test_seeds = list(range(seed + episodes, seed + episodes + test_episodes))
    common = (steps, horizon, time_limit, mip_gap)
    methods = [("milp",)] + [("runs", str(networks), (n,)) for n in names]
    executor = executor or LocalExecutor(1)
    milp, *results = _closed_loop(executor, case, methods, sel_seeds, common, progress, "closed-loop tests", reference)
    scored = []
    for name, r in zip(names, results):
        g = gaps(r["costs"], milp["costs"])
        scored.append((float(g.mean()), name, {"mean_gap": float(g.mean()), "max_gap": float(g.max()),
                                               "feasible_before_fallback": r["feasible_before_fallback"],
                                               "seconds_per_step": r["seconds_per_step"]}))
    scored.sort(key=lambda t: (t[0], t[1]))
    chosen = scored[:size]
    held_out = None
    if test_seeds:
        chosen_names = tuple(n for _, n, _ in chosen)
        ref, ens = _closed_loop(executor, case, [("milp",), ("runs", str(networks), chosen_names)], test_seeds,
                                common, progress, "held-out test", reference)
        g = gaps(ens["costs"], ref["costs"])
        held_out = {"episodes": len(test_seeds), "seeds": [test_seeds[0], test_seeds[-1]], "steps": ens["steps"],
                    "mean_gap": float(g.mean()), "max_gap": float(g.max()),
                    "feasible_before_fallback": ens["feasible_before_fallback"],
                    "seconds_per_step": ens["seconds_per_step"], "milp_seconds_per_step": ref["seconds_per_step"]}
    return write_models(out, networks, info, chosen, {"episodes": episodes, "seeds": [seed, seed + episodes - 1],
                        "steps": steps, "milp_costs": milp["costs"], "ranked": [
                            {"name": n, **s} for _, n, s in scored]}, held_out, net)


def _closed_loop(executor: Executor, case: str, methods: list[tuple], seeds: list[int], common: tuple,
                 progress: bool, desc: str, reference: Path | None = None) -> list[dict]:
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
        out.append({"costs": [r["costs"][0] for r in rs], "steps": steps,
                    "feasible_before_fallback": sum(r["feasible_before_fallback"] * r["steps"] for r in rs) / max(steps, 1),
                    "seconds_per_step": sum(r["seconds_per_step"] * r["steps"] for r in rs) / max(steps, 1)})
    return out


