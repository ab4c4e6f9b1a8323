"""Every method on the same closed-loop episodes, one resumable job per (method, episode).

Episodes are drawn by seed (``EpisodeSpec.draw``): the same start state, depot stocks and demand
realisation for every method. Each finished job is a JSON file under ``DIR/runs``; a rerun skips it.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from tqdm import tqdm

from service.evaluation.methods import Method
from service.learning.parallel import Executor, LocalExecutor
from service.mpc.episode import EpisodeSpec, episode
from service.network.loader import load_case


def episode_job(job: tuple) -> dict:
    """Run one method on one episode; returns per-step realised costs, times and sources.

    A controller that finds no schedule answers so (status and reason) and the episode ends there: the steps so
    far are kept and ``aborted`` records why, so one failed episode does not cost the other jobs' results.
    """
    method_dict, case, seed, steps, horizon = job
    method = Method(**method_dict)
    net = load_case(case)
    spec = EpisodeSpec.draw(net, seed)
    ep = episode(net, method.controller(net), spec, steps, horizon, method.forecast)
    records = ep.steps
    stopped = ep.stopped
    return {
        "method": method.key, "seed": seed, "s0": spec.s0, "cost": float(sum(s.stage_cost for s in records)),
        "aborted": None if stopped is None else stopped.reason,
        "aborted_status": None if stopped is None else stopped.status.value,
        "steps": [{"s0": s.s0, "stage_cost": s.stage_cost, "time": s.outcome.time, "cpu": s.outcome.cpu,
                   "source": s.outcome.source, "status": s.result.status.value,
                   "objective": s.result.objective}
                  for s in records],
    }


def _path(out: Path, key: str, seed: int) -> Path:
    return out / "runs" / f"{key}-{seed}.json"


def evaluate(case: str, methods: list[Method], seeds: list[int], steps: int, horizon: int, out: Path,
             executor: Executor | None = None, progress: bool = True) -> dict[str, list[dict]]:
    """Run (or resume) every available method on every seed; returns results per method key."""
    out = Path(out)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    runnable = [m for m in methods if m.unavailable() is None]
    jobs = [(asdict(m), case, s, steps, horizon) for m in runnable for s in seeds if not _path(out, m.key, s).exists()]
    bar = tqdm(total=len(jobs), desc="evaluation", unit="episode", disable=not progress)
    for _, result in (executor or LocalExecutor(1)).run(episode_job, jobs):
        _path(out, result["method"], result["seed"]).write_text(json.dumps(result))
        bar.update(1)
    bar.close()
    return {m.key: [json.loads(_path(out, m.key, s).read_text()) for s in seeds] for m in runnable}
