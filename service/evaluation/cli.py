"""``resched evaluate``: Table 2 on the same closed-loop episodes, or ``--scaling`` of solve cost with the work."""

from __future__ import annotations

import argparse
import json
import platform
from pathlib import Path

from service.learning.parallel import BACKENDS, make_executor
from service.network.loader import load_case

REPO_MODELS = Path(__file__).resolve().parents[2] / "models"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("evaluate", help="compare the controllers with the MILP benchmark in closed loop")
    p.add_argument("--case", default="beijing")
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--steps", type=int, default=30)
    p.add_argument("--seed", type=int, default=500_000, help="first episode seed (disjoint from training seeds)")
    p.add_argument("--horizon", type=int, default=40)
    p.add_argument("--models", default=str(REPO_MODELS), help="ensemble on the reduced state (VI, VII)")
    p.add_argument("--full-models", default=None, help="ensemble trained on the full state (IV, V)")
    p.add_argument("--methods", default="I,II,III,IV,V,VI,VII,VII-topk,VII-forecast")
    p.add_argument("--benchmark-limit", type=float, default=600.0, help="time limit of (I), s")
    p.add_argument("--top-k", type=int, default=4)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--backend", choices=BACKENDS, default="local")
    p.add_argument("--address", default=None, help="Ray cluster address")
    p.add_argument("--scaling", action="store_true", help="solve times and sizes over horizons and lines instead")
    p.add_argument("--states", type=int, default=3, help="states per configuration with --scaling")
    p.add_argument("--horizons", default="20,40,60,80")
    p.add_argument("--time-limit", type=float, default=240.0, help="MILP time limit with --scaling, s")
    p.add_argument("--out", type=Path, default=Path("out/evaluation"))
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    # The offline extra (matplotlib, tqdm) is imported here, not at registration, so `resched serve` runs without it.
    from service.evaluation.methods import default_methods
    from service.evaluation.report import write_report
    from service.evaluation.run import evaluate
    from service.evaluation.scaling import scaling
    from service.evaluation.scaling_report import write_scaling

    args.out.mkdir(parents=True, exist_ok=True)
    machine = f"{platform.machine()}, {__import__('os').cpu_count()} cores"
    if args.scaling:
        from tqdm import tqdm

        horizons = tuple(int(h) for h in args.horizons.split(","))
        net = load_case(args.case)
        bar = tqdm(total=len(horizons) + len(net.lines) - 1, desc="scaling", unit="config")
        rows = scaling(net, horizons, args.states, args.time_limit, progress=lambda r: bar.update(1))
        bar.close()
        path = write_scaling(rows, args.out, {"case": args.case, "states per configuration": args.states,
                                              "MILP time limit s": args.time_limit, "machine": machine})
        print(path.read_text())
        return 0
    wanted = args.methods.split(",")
    methods = [m for m in default_methods(args.models, args.full_models, args.benchmark_limit, 240.0, args.top_k)
               if m.key in wanted]
    if "I" not in [m.key for m in methods]:
        raise SystemExit("--methods must include I: it is the reference of every gap")
    for m in methods:
        if m.unavailable():
            print(f"not run: {m.label}: {m.unavailable()}")
    seeds = list(range(args.seed, args.seed + args.episodes))
    results = evaluate(args.case, methods, seeds, args.steps, args.horizon, args.out,
                       make_executor(args.backend, args.workers, args.address))
    scale = {"case": args.case, "episodes": args.episodes, "steps per episode": args.steps,
             "steps run": sum(len(r["steps"]) for r in results["I"]), "horizon": args.horizon,
             "benchmark limit s": args.benchmark_limit, "machine": machine}
    path = write_report(results, methods, args.out, scale)
    print(path.read_text())
    (args.out / "scale.json").write_text(json.dumps(scale, indent=1))
    return 0
