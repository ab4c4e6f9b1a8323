"""``resched dataset generate``, ``resched train``, ``resched ensemble select``, ``resched models verify``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from service.learning.parallel import BACKENDS, make_executor

DEFAULT_GRID = Path(__file__).parent / "grids" / "default.yaml"


def _parallel(p: argparse.ArgumentParser, workers: int = 1) -> None:
    p.add_argument("--workers", type=int, default=workers, help="parallel jobs (1: in this process)")
    p.add_argument("--backend", choices=BACKENDS, default="local", help="local process pool or a Ray cluster")
    p.add_argument("--address", default=None, help="Ray cluster address (ray backend; default: start locally)")


def register(sub: argparse._SubParsersAction) -> None:
    ds = sub.add_parser("dataset", help="closed-loop training data (Alg. 1)")
    ds_sub = ds.add_subparsers(dest="dataset_command", required=True)
    g = ds_sub.add_parser("generate", help="MILP-controlled episodes into resumable shards")
    g.add_argument("--case", default="beijing")
    g.add_argument("--episodes", type=int, required=True)
    g.add_argument("--steps", type=int, default=30)
    g.add_argument("--horizon", type=int, default=40)
    g.add_argument("--time-limit", type=float, default=240.0, help="MILP time limit per step (s)")
    g.add_argument("--mip-gap", type=float, default=1e-3)
    g.add_argument("--segments", type=int, default=4, help="N_s, rate segments of the reduced state")
    g.add_argument("--segment-length", type=int, default=9, help="H, services per segment")
    g.add_argument("--seed", type=int, default=0, help="first episode seed; episode i uses seed + i")
    g.add_argument("--out", type=Path, required=True)
    _parallel(g)
    g.set_defaults(func=run_generate)

    t = sub.add_parser("train", help="train every configuration of a grid on a dataset")
    t.add_argument("--data", type=Path, nargs="+", required=True,
                   help="dataset directories (several combine: same case, horizon and reduction, distinct seeds)")
    t.add_argument("--grid", type=Path, default=DEFAULT_GRID, help="grid YAML (default: the 64-config grid)")
    t.add_argument("--out", type=Path, required=True)
    t.add_argument("--state", choices=("reduced", "full"), default="reduced",
                   help="the learning state the networks read (full: method (V) of the evaluation)")
    _parallel(t)
    t.set_defaults(func=run_train)

    e = sub.add_parser("ensemble", help="ensemble formation (Alg. 2)")
    e_sub = e.add_subparsers(dest="ensemble_command", required=True)
    s = e_sub.add_parser("select", help="rank trained networks in closed loop and write models/")
    s.add_argument("--networks", type=Path, required=True, help="the --out directory of `resched train`")
    s.add_argument("--episodes", type=int, default=10, help="closed-loop episodes per network")
    s.add_argument("--test-episodes", type=int, default=0, help="held-out episodes for the selected ensemble")
    s.add_argument("--steps", type=int, default=30)
    s.add_argument("--size", type=int, default=15, help="|I|, networks kept")
    s.add_argument("--seed", type=int, default=100_000, help="first episode seed (keep clear of the dataset's)")
    s.add_argument("--time-limit", type=float, default=240.0)
    s.add_argument("--reference", type=Path, default=None,
                   help="JSON file that keeps the MILP's closed-loop results per episode across selections")
    s.add_argument("--out", type=Path, default=Path("models"))
    _parallel(s)
    s.set_defaults(func=run_select)

    m = sub.add_parser("models", help="the bundled ensemble")
    m_sub = m.add_subparsers(dest="models_command", required=True)
    v = m_sub.add_parser("verify", help="check the weight files against the manifest's checksums")
    v.add_argument("--models", type=Path, default=Path("models"))
    v.set_defaults(func=run_verify)


def _executor(args):
    return make_executor(args.backend, args.workers, args.address)


def run_generate(args) -> int:
    from service.learning.dataset import DataSettings, generate

    settings = DataSettings(args.case, args.steps, args.horizon, args.time_limit, args.mip_gap, args.segments,
                            args.segment_length)
    manifest = generate(args.out, settings, args.episodes, args.seed, _executor(args))
    print(json.dumps(manifest["counts"]))
    return 0


def run_train(args) -> int:
    from service.learning.train import sweep

    for s in sweep(args.data, args.grid, args.out, _executor(args), state=args.state):
        print(f"{s['name']:<32} epochs {s['epochs']:>4}  val {s['best_val_loss']:.4f}  "
              f"test acc {s['test_accuracy']:.3f}  {s['seconds']:.0f} s")
    return 0


def run_select(args) -> int:
    from service.learning.selection import select

    m = select(args.networks, args.out, args.episodes, args.size, args.seed, args.steps, args.test_episodes,
               args.time_limit, executor=_executor(args), reference=args.reference)
    for n in m["networks"]:
        sc = n["scores"]
        print(f"{n['rank']:>2} {n['name']:<32} gap {100 * sc['mean_gap']:6.2f} % (max {100 * sc['max_gap']:6.2f} %)"
              f"  feasible {100 * sc['feasible_before_fallback']:5.1f} %")
    if m["held_out"]:
        h = m["held_out"]
        print(f"held-out ({h['episodes']} episodes): gap {100 * h['mean_gap']:.2f} % (max {100 * h['max_gap']:.2f} %), "
              f"feasible before fallback {100 * h['feasible_before_fallback']:.1f} %")
    print(f"wrote {args.out / 'manifest.json'} ({m['version']})")
    return 0


def run_verify(args) -> int:
    from service.learning.manifest import verify

    problems = verify(args.models)
    for p in problems:
        print(p, file=sys.stderr)
    if not problems:
        print(f"{args.models}: all weight files match the manifest")
    return 1 if problems else 0
