"""Warm starts per dispatch stream: LP iterations with interleaved streams against one stream at a time.

Run: ``.venv/bin/python -m bench.streams [--streams 8] [--steps 12]``. In process (no HTTP: the figure is the
simplex iterations, which the transport does not change), the bundled ensemble, polish and bound off.
``--streams`` closed-loop episodes (EpisodeSpec seeds from 910000, unseen in datasets/) are run three ways, each on
its own plants from the same starts:

- ``single``: one episode after the other, each on a fresh controller (every request follows its own previous state);
- ``interleaved_per_stream``: one controller, the episodes' steps round-robin, each episode its own ``stream``;
- ``interleaved_one_stream``: the same round-robin on one stream (the behaviour before per-stream warm starts).

Reports the LP iterations per request (all fixed-integer LP solves of the request), median and p95, over the
steps after each episode's first (the first of a stream has no basis of its own), and the ratio of each
interleaved median to the single-stream one (target of issue 14: <= 2 with per-stream warm starts).
Writes bench/results/streams.json.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np
import torch

from lab.simulation.episode import EpisodeSpec, max_steps, scenario
from lab.simulation.plant import Plant
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.outcome import NOT_LP
from service.control.registry import load_predictor
from service.network.loader import load_case

REPO = Path(__file__).resolve().parents[1]
SEED0 = 910_000


def lp_iterations(res) -> int:
    return int(sum(a.iterations for a in res.attempts if a.source not in NOT_LP))


def plants(net, n: int, horizon: int, steps: int) -> list[Plant]:
    out, seed = [], SEED0
    while len(out) < n:
        spec = EpisodeSpec.draw(net, seed)
        seed += 1
        if max_steps(net, spec.s0, horizon, steps) == steps:
            out.append(Plant(net, scenario(net, spec)[0], spec.s0, spec.depot))
    return out


def run(net, predictor, horizon: int, steps: int, n: int, mode: str) -> list[dict]:
    ps = plants(net, n, horizon, steps)
    cfg = ControlConfig.offline(
        budget_s=60.0, milp_s=5.0
    )  # iterations are the measure: a loaded machine must not cut them
    rows = []
    if mode == "single":
        for i, plant in enumerate(ps):
            ctl = Controller(net, predictor, cfg)
            for step in range(steps):
                res = ctl.decide(plant.state(horizon))
                rows.append({"episode": i, "step": step, "iterations": lp_iterations(res), "source": res.source})
                plant.apply(res.decision())
        return rows
    ctl = Controller(net, predictor, cfg)
    for step in range(steps):
        for i, plant in enumerate(ps):
            stream = f"stream-{i}" if mode == "interleaved_per_stream" else "default"
            res = ctl.decide(plant.state(horizon), stream=stream)
            if res.result is None:
                raise SystemExit(
                    f"{mode} step {step} episode {i}: {res.status}: {res.reason}: "
                    f"{[(a.source, a.status, round(a.time, 2)) for a in res.attempts]}"
                )
            rows.append({"episode": i, "step": step, "iterations": lp_iterations(res), "source": res.source})
            plant.apply(res.decision())
    return rows


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="beijing")
    ap.add_argument("--horizon", type=int, default=40)
    ap.add_argument("--streams", type=int, default=8)
    ap.add_argument("--steps", type=int, default=12)
    ap.add_argument("--out", type=Path, default=REPO / "bench" / "results" / "streams.json")
    args = ap.parse_args()
    net = load_case(args.case)
    predictor = load_predictor(REPO / "models", net)
    torch.set_num_threads(1)  # as the service sets it (RESCHED_TORCH_THREADS)
    summary = {"case": args.case, "streams": args.streams, "steps": args.steps, "machine": platform.platform()}
    rows = {}
    for mode in ("single", "interleaved_per_stream", "interleaved_one_stream"):
        rows[mode] = run(net, predictor, args.horizon, args.steps, args.streams, mode)
        it = np.array([r["iterations"] for r in rows[mode] if r["step"] > 0], float)
        summary[mode] = {
            "requests": len(it),
            "median": float(np.median(it)),
            "p95": float(np.percentile(it, 95)),
            "mean": float(it.mean()),
        }
        print(mode, summary[mode], flush=True)
    base = summary["single"]["median"]
    summary["ratio_to_single"] = {
        m: summary[m]["median"] / base for m in ("interleaved_per_stream", "interleaved_one_stream")
    }
    summary["target"] = "interleaved_per_stream median <= 2 x single (issue 14)"
    summary["target_met"] = summary["ratio_to_single"]["interleaved_per_stream"] <= 2.0
    args.out.write_text(json.dumps({"summary": summary, "rows": rows}, indent=1))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
