"""Anytime benchmark: the learned plan, then a MILP polish within the budget, and the certified gap of each answer.

Run (long: the reference MILPs take minutes each; resumable, so run it in the background with a log)::

    nice -n 10 .venv/bin/python -m bench.anytime > /tmp/anytime.log 2>&1 &

Held-out states across the day: plant states at an episode start drawn with ``EpisodeSpec`` seeds from 900000 on
(the datasets use seeds 0-24 and 1000-1084, the evaluation 500000+), sorted into three parts of the day by the
window start ``s0`` until each part has ``--per-part`` states. For each state:

- a reference MILP (mip_rel_gap 1e-4, ``--reference-limit`` s), solved once and cached in
  ``bench/results/anytime-reference.json`` (keyed by seed, with a digest of the state so a changed plant is noticed);
- the in-process controller (bundled ensemble, no HTTP, no database) with ``polish_s`` in ``--polish`` (default
  0, 2, 5, 10 s; 0 = off), each state answered cold (a fresh controller: no basis or plan from another state).

Reports latency p50/max, the gap of the answer to the reference optimum and its certified gap, mean and max per
part of the day, and the targets of issue 16. Writes ``bench/results/anytime.json``.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from lab.simulation.episode import EpisodeSpec, scenario, seeds_by_bin
from lab.simulation.plant import Plant
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.mpc.solve import solve_milp
from service.mpc.state import MpcState
from service.network.case import Network
from service.network.loader import load_case

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
SEED0 = 900_000
# Parts of the day by platform-0 window start (Beijing: s0 = 30 is about 06:04, 77 about 09:12, 124 about 12:20).
SERVED = ControlConfig.served()  # the service's defaults (ControlConfig has none of its own)
PARTS = (("morning", 30, 77), ("midday", 77, 124), ("afternoon", 124, 170))


def held_out_states(net: Network, per_part: int, horizon: int = 40) -> list[tuple[str, int, MpcState]]:
    """``(part, seed, state)``: the first ``per_part`` drawn episode starts of each part of the day."""
    out: list[tuple[str, int, MpcState]] = []
    seeds = seeds_by_bin(net, SEED0, per_part, [(lo, hi) for _, lo, hi in PARTS])  # per_part of each, in order
    for i, seed in enumerate(seeds):
        spec = EpisodeSpec.draw(net, seed)
        realised, _ = scenario(net, spec)
        out.append((PARTS[i // per_part][0], seed, Plant(net, realised, spec.s0, spec.depot).state(horizon)))
    return sorted(out, key=lambda r: (r[2].s0, r[1]))


def digest(state: MpcState) -> str:
    h = hashlib.sha256(str(state.s0).encode())
    for ls in state.lines:
        for name in ("departure", "arrival", "running", "units", "boarded", "waiting", "rates"):
            h.update(np.ascontiguousarray(getattr(ls, name), dtype=float).tobytes())
        h.update(str(ls.depot).encode())
    return h.hexdigest()[:16]


def load(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def save(path: Path, data: dict) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(path)


def references(net: Network, states, path: Path, time_limit: float) -> dict:
    """The MILP optimum (1e-4) of every state, computed once and cached in ``path`` (resumes where it stopped)."""
    cache = load(path)
    for part, seed, state in states:
        key, dg = str(seed), digest(state)
        done = cache.get(key)
        if (
            done is not None
            and done["digest"] == dg
            and (done["status"] == "optimal" or done["time_limit_s"] >= time_limit)
        ):
            continue  # solved, or stopped at a limit at least as long as this one
        t = time.perf_counter()
        res = solve_milp(net, state, time_limit, 1e-4)
        cache[key] = {
            "part": part,
            "s0": state.s0,
            "digest": dg,
            "status": res.status.value,
            "objective": res.objective,
            "bound": res.dual_bound,
            "mip_gap": res.mip_gap,
            "time_s": time.perf_counter() - t,
            "nodes": res.nodes,
            "time_limit_s": time_limit,
        }
        save(path, cache)
        print(
            f"reference seed={seed} s0={state.s0} {part}: {res.status.value} {res.objective} "
            f"gap {res.mip_gap} in {cache[key]['time_s']:.1f} s",
            flush=True,
        )
    return cache


def run_one(
    net: Network,
    predictor,
    state: MpcState,
    polish_s: float,
    budget_s: float,
    descent_share: float = SERVED.polish_descent_share,
) -> dict:
    """One answer of a fresh controller (cold: no basis or plan of another state), as the service configures it."""
    ctl = Controller(
        net,
        predictor,
        ControlConfig.served(
            budget_s=budget_s,
            milp_s=min(SERVED.milp_s, budget_s),
            certify=True,
            polish_s=polish_s,
            polish_descent_share=descent_share,
        ),
    )
    t, c = time.perf_counter(), time.process_time()
    res = ctl.decide(state)
    latency, cpu = time.perf_counter() - t, time.process_time() - c
    ctl.close()
    learned = next(
        (
            a.objective
            for a in res.attempts
            if a.source.startswith(("network:", "fallback:")) and a.objective is not None
        ),
        None,
    )
    q, p = res.quality, res.polish
    return {
        "latency_s": latency,
        "cpu_s": cpu,
        "outcome": res.status.value,
        "source": res.source,
        "objective": res.objective,
        "learned_objective": learned,
        "bound": q and q.bound,
        "bound_source": q and q.bound_source and q.bound_source.value,
        "certified_gap_pct": q and q.certified_gap_pct,
        "polish": p and p.outcome.value,
        "polish_time_s": p and p.time_s,
        "polish_reason": p and p.reason,
        "timings": res.timings,
        "descent_moves": p and p.descent_moves,
        "extended": p and p.extended,
        "extension_end": p and p.extension_end,
        "attempts": [[a.source, a.status, round(a.time, 4), a.iterations] for a in res.attempts],
    }


def gap_pct(objective: float | None, reference: float) -> float | None:
    return None if objective is None else (objective - reference) / abs(reference) * 100


def stats(xs) -> dict:
    a = np.asarray([x for x in xs if x is not None], float)
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "mean": float(a.mean()), "p50": float(np.percentile(a, 50)), "max": float(a.max())}


def summarise(rows: list[dict], polish: list[float]) -> dict:
    out = {}
    for ps in polish:
        mine = [r for r in rows if r["polish_s"] == ps]
        extended = [r for r in mine if r.get("extended")]
        block = {
            "latency_s": stats([r["latency_s"] for r in mine]),
            "cpu_s": stats([r.get("cpu_s") for r in mine]),
            "polish_time_s": stats([r["polish_time_s"] for r in mine if r["polish"] in ("improved", "unchanged")]),
        }
        for part in [name for name, _, _ in PARTS] + ["all"]:
            sel = [r for r in mine if part in ("all", r["part"])]
            block[part] = {
                "states": len(sel),
                "gap_to_optimum_pct": stats([r["gap_to_optimum_pct"] for r in sel]),
                "certified_gap_pct": stats([r["certified_gap_pct"] for r in sel]),
                "latency_s": stats([r["latency_s"] for r in sel]),
                "polish": {
                    o: sum(r["polish"] == o for r in sel) for o in ("improved", "unchanged", "failed", "skipped")
                },
                "extended": sum(bool(r.get("extended")) for r in sel),
            }
        block["targets_met"] = {
            "gap_to_optimum_mean_le_0.1_pct_every_part": all(
                block[p]["gap_to_optimum_pct"].get("mean", 9e9) <= 0.1 for p, _, _ in PARTS
            ),
            "gap_to_optimum_max_le_0.5_pct_every_part": all(
                block[p]["gap_to_optimum_pct"].get("max", 9e9) <= 0.5 for p, _, _ in PARTS
            ),
            "certified_gap_le_1_pct_every_answer": block["all"]["certified_gap_pct"].get("max", 9e9) <= 1.0,
            # An answer the budget by need extends (certified above the target at the cap) may end up to
            # POLISH_MAX_S after the request; every other answer within the cap.
            "latency_max_le_cap_plus_1_s": max((r["latency_s"] for r in mine if not r.get("extended")), default=0)
            <= ps + 1.0,
            "latency_max_le_polish_max_plus_1_s_extended": max((r["latency_s"] for r in extended), default=0)
            <= max(ps, SERVED.polish_max_s) + 1.0,
        }
        out[f"polish_{ps:g}s"] = block
    return out


def report(summary: dict) -> str:
    """The summary as a short markdown table (bench/results/anytime.md), written from the same figures."""
    ref = summary["reference"]
    lines = [
        f"# Anytime answers: polish off / on ({summary['case']}, {summary['states']} held-out states)",
        "",
        f"`python -m bench.anytime` on {summary['machine']}, models {summary.get('models', '-')}; "
        f"{summary['shared_machine']}. Budget "
        f"{summary['budget_s']:g} s, descent share {summary.get('descent_share', 0):g} of the polish cap, "
        f"past it up to {summary.get('polish_max_s', 0):g} s while the certified gap is above "
        f"{summary.get('polish_target_gap', 0) * 100:g} %. Reference: MILP at mip_rel_gap 1e-4, {ref['time_limit_s']:g} s limit, optimal on "
        f"{ref['optimal']} of {summary['states']} (the others: best known). Gap to optimum = (objective - "
        "reference) / reference; certified gap = (objective - bound) / objective; both in %.",
        "",
        "| polish | part | latency p50 / max (s) | CPU p50 / max (s) | gap to optimum mean / max | certified mean / max "
        "| improved / unchanged / failed / skipped | extended past the cap |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, block in summary["results"].items():
        for part in ("morning", "midday", "afternoon", "all"):
            b = block[part]
            g, c, lat = b["gap_to_optimum_pct"], b["certified_gap_pct"], b["latency_s"]
            cpu = block["cpu_s"] if part == "all" else {}
            po = b["polish"]
            f = lambda d, k, fmt: format(d[k], fmt) if k in d else "-"  # noqa: E731
            lines.append(
                f"| {name.removeprefix('polish_')} | {part} | {f(lat, 'p50', '.2f')} / {f(lat, 'max', '.2f')} "
                f"| {f(cpu, 'p50', '.2f')} / {f(cpu, 'max', '.2f')} "
                f"| {f(g, 'mean', '.3f')} / {f(g, 'max', '.3f')} ({g['n']}) | {f(c, 'mean', '.3f')} / "
                f"{f(c, 'max', '.3f')} ({c['n']}) | {po['improved']} / {po['unchanged']} / {po['failed']} / "
                f"{po['skipped']} | {b.get('extended', '-')} |"
            )
    lines += ["", "Targets (issue 16) per polish setting:", ""]
    for name, block in summary["results"].items():
        met = ", ".join(f"{k}: {'met' if v else 'NOT met'}" for k, v in block["targets_met"].items())
        lines.append(f"- {name}: {met}")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="beijing")
    ap.add_argument("--per-part", type=int, default=10)
    ap.add_argument("--reference-limit", type=float, default=1800.0)
    ap.add_argument("--references-only", action="store_true")
    ap.add_argument("--polish", type=float, nargs="+", default=[0.0, 2.0, 5.0, 10.0])
    ap.add_argument("--budget", type=float, default=SERVED.budget_s, help="the control budget (RESCHED_BUDGET_S)")
    ap.add_argument(
        "--descent-share",
        type=float,
        default=SERVED.polish_descent_share,
        help="share of the polish cap for the descent (RESCHED_POLISH_DESCENT_SHARE; 0 = off)",
    )
    ap.add_argument("--fresh", action="store_true", help="recompute the controller runs (the references stay cached)")
    ap.add_argument("--out", type=Path, default=RESULTS / "anytime.json")
    ap.add_argument(
        "--models", type=Path, default=REPO / "models", help="the ensemble to serve (default: the bundled one)"
    )
    ap.add_argument(
        "--machine-note",
        default="2 cores, other jobs running: latencies are upper bounds",
        help="what else ran on the machine during the controller runs (written into the report)",
    )
    args = ap.parse_args()
    net = load_case(args.case)
    states = held_out_states(net, args.per_part)
    print(f"{len(states)} states: s0 = {[s.s0 for _, _, s in states]}", flush=True)
    refs = references(net, states, RESULTS / "anytime-reference.json", args.reference_limit)
    if args.references_only:
        return 0
    import torch

    from service.control.registry import load_predictor

    predictor = load_predictor(args.models, net)
    torch.set_num_threads(1)  # as the service sets it (RESCHED_TORCH_THREADS)
    run_one(net, predictor, states[0][2], 0.0, args.budget)  # torch's first call is slow: not a measurement
    runs_path = args.out.with_name(args.out.stem + "-runs.json")  # bench/results/anytime-runs.json by default
    runs = {} if args.fresh else load(runs_path)
    for ps in args.polish:
        for part, seed, state in states:
            key = f"{ps:g}:{seed}"
            if key in runs:
                continue
            row = run_one(net, predictor, state, ps, args.budget, args.descent_share)
            row |= {"part": part, "seed": seed, "s0": state.s0, "polish_s": ps}
            runs[key] = row
            save(runs_path, runs)
            print(
                f"polish {ps:>4g} s  {part:<9} s0={state.s0:>3} {row['source']!s:<18} {row['latency_s']:6.2f} s  "
                f"gap {gap_pct(row['objective'], refs[str(seed)]['objective'])} %  "
                f"certified {row['certified_gap_pct']} %  {row['polish']}",
                flush=True,
            )
    rows = []
    for r in runs.values():  # the gaps against the references as cached now (a reference may have been re-solved)
        if r["polish_s"] in args.polish:
            ref = refs[str(r["seed"])]
            rows.append(
                r
                | {
                    "reference": ref["objective"],
                    "reference_status": ref["status"],
                    "gap_to_optimum_pct": gap_pct(r["objective"], ref["objective"]),
                }
            )
    summary = {
        "case": args.case,
        "states": len(states),
        "budget_s": args.budget,
        "polish_target_gap": SERVED.polish_target_gap,
        "polish_max_s": SERVED.polish_max_s,
        "machine": platform.platform(),
        "descent_share": args.descent_share,
        "models": json.loads((args.models / "manifest.json").read_text())["version"],
        "shared_machine": args.machine_note,
        "reference": {
            "mip_rel_gap": 1e-4,
            "time_limit_s": args.reference_limit,
            "optimal": sum(refs[str(s)]["status"] == "optimal" for _, s, _ in states),
            "time_s": stats([refs[str(s)]["time_s"] for _, s, _ in states]),
        },
        "results": summarise(rows, args.polish),
    }
    save(args.out, {"summary": summary, "rows": rows})
    args.out.with_suffix(".md").write_text(report(summary))
    print(json.dumps(summary, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
