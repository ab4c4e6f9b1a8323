"""Robustness benchmark (issue 30): the served answer and the networks alone against the MILP, per part of the
day and demand, on held-out states; and whole closed-loop episodes at light and heavy demand.

Run (the reference MILPs take minutes; they are cached, so a rerun on another controller is cheap)::

    nice -n 10 .venv/bin/python -m bench.robust --states-per-cell 1 --reference-limit 90 --loop-milp-limit 20 --time-scale 3

Cells (:mod:`bench.robust_cells`): four parts of the day (s0 26-45, 45-80, 80-125, 125-171) x six demand settings
(all lines x0.25, x0.5, x1, x2.5; uneven, one line x2.5 and one x0.25; varying within the horizon, 0.5 <-> 2.5),
states from held-out seeds 9,000,000 on. Per state:

- the reference: the MILP at mip_rel_gap 1e-4 within ``--reference-limit`` s, with its certified bound (cached in
  ``bench/results/robust-cache/``, keyed by the state's digest);
- the networks alone: the served configuration with the polish off (the first LP-feasible member, bounded by the
  LP relaxation; certified above the target gap, the cheapest of the members' plans, each member's units in the
  planned train order among them);
- as served: the configuration the service builds from its settings (:meth:`ControlConfig.from_settings`; the
  environment's ``RESCHED_*`` apply, as in the service).

Each answer is a fresh controller's (cold). ``--time-scale`` multiplies the budgets (``*_s`` fields but the guard)
on a loaded machine. Writes ``robust.json``, ``robust.md`` and ``robust.png`` to ``--out`` and logs to ``--log``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import platform
import sys
import time
from dataclasses import fields, replace
from pathlib import Path

from bench.robust_cache import CACHE, certified_gap_pct, digest, milp
from bench.robust_cells import Cell, CellError, by_cell, cells, gap_pct, in_trained_range
from bench.robust_loop import closed_loop, loop_settings
from lab.learning.selection import demand_range
from lab.simulation.episode import EpisodeSpec, scenario
from lab.simulation.plant import Plant
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.registry import load_predictor
from service.mpc.state import MpcState
from service.network.case import Network
from service.network.loader import load_case
from service.revision import source_revision
from service.settings import Settings

REPO = Path(__file__).resolve().parents[1]
RESULTS = REPO / "bench" / "results"
REFERENCE_GAP = 1e-4
log = logging.getLogger("bench.robust")


def cell_state(net: Network, cell: Cell, seed: int, horizon: int) -> MpcState:
    """The plant state of ``seed`` at the cell's window start, under the cell's demand (plant and forecast)."""
    s0 = cell.s0(seed)
    spec = EpisodeSpec(seed, s0, EpisodeSpec.draw(net, seed).depot)
    realised, _ = scenario(net, spec, scaling=cell.demand.scaling(net, s0, horizon))
    return Plant(net, realised, s0, spec.depot).state(horizon)


def scaled_config(config: ControlConfig, scale: float) -> ControlConfig:
    """``config`` with every time budget (a float field ending in ``_s``, but the polish guard) times ``scale``."""
    if scale == 1.0:
        return config
    return replace(
        config,
        **{
            f.name: getattr(config, f.name) * scale
            for f in fields(config)
            if f.name.endswith("_s") and f.name != "polish_guard_s" and isinstance(getattr(config, f.name), float)
        },
    )


def answer(net: Network, predictor, config: ControlConfig, state: MpcState) -> dict:
    """One cold answer: objective, source, latency, certified gap and the out-of-distribution verdict."""
    ctl = Controller(net, predictor, config)
    t = time.perf_counter()
    res = ctl.decide(state)
    latency = time.perf_counter() - t
    ctl.close()
    q = res.quality
    ood = getattr(res, "in_distribution", None)
    return {
        "objective": res.objective,
        "source": res.source,
        "status": res.status.value,
        "latency_s": latency,
        "certified_gap_pct": None if q is None else q.certified_gap_pct,
        "ood_score": None if ood is None else ood.score,
        "verdict": None if ood is None else ood.verdict.value,
        "polish": None if res.polish is None else res.polish.outcome.value,
    }


def run_cells(
    net: Network,
    predictor,
    served: ControlConfig,
    chosen: list[Cell],
    per_cell: int,
    horizon: int,
    reference_limit: float,
    cache: Path = CACHE,
) -> tuple[list[dict], dict]:
    from tqdm import tqdm

    network_cfg = replace(served, polish_s=0.0)
    rows, refs = [], {}
    jobs = [(c, seed) for c in chosen for seed in c.seeds(per_cell)]
    for cell, seed in tqdm(jobs, desc="states", unit="state"):
        state = cell_state(net, cell, seed, horizon)
        ref = milp(net, state, reference_limit, REFERENCE_GAP, cache=cache)
        refs[f"{cell.name}#{seed}"] = {k: ref[k] for k in ("s0", "status", "objective", "bound", "time_s")} | {
            "certified_gap_pct": certified_gap_pct(ref),
            "digest": digest(state),
        }
        log.info(
            "%s seed %d s0 %d: reference %s %.6g (certified %.3g %%) in %.1f s",
            cell.name,
            seed,
            state.s0,
            ref["status"],
            ref["objective"] or float("nan"),
            certified_gap_pct(ref) or float("nan"),
            ref["time_s"],
        )
        for setting, cfg in (("network", network_cfg), ("served", served)):
            a = answer(net, predictor, cfg, state)
            row = {
                "cell": cell.name,
                "part": cell.part.name,
                "demand": cell.demand.name,
                "seed": seed,
                "s0": state.s0,
                "setting": setting,
                "gap_pct": gap_pct(a["objective"], ref["objective"]),
                "reference_certified_gap_pct": certified_gap_pct(ref),
            } | a
            rows.append(row)
            log.info(
                "  %-7s %s gap %s %% certified %s %% in %.2f s (%s)",
                setting,
                a["source"],
                _fmt(row["gap_pct"]),
                _fmt(a["certified_gap_pct"]),
                a["latency_s"],
                a["verdict"],
            )
    return rows, refs


def _fmt(x) -> str:
    return "-" if x is None else f"{x:.3g}"


def summary(rows: list[dict], refs: dict, chosen: list[Cell], trained: tuple[float, float]) -> dict:
    net_cells, served_cells = by_cell(rows, "network"), by_cell(rows, "served")
    served_rows = [r for r in rows if r["setting"] == "served"]
    certs = [r["certified_gap_pct"] for r in served_rows if r["certified_gap_pct"] is not None]
    nominal = sorted(r["latency_s"] for r in served_rows if r["demand"] == "x1")
    out = {
        "served_gap_mean_pct_by_cell": {c: s["gap_pct"].get("mean") for c, s in served_cells.items()},
        "served_gap_max_pct_by_cell": {c: s["gap_pct"].get("max") for c, s in served_cells.items()},
        "network_gap_mean_pct_by_cell": {c: s["gap_pct"].get("mean") for c, s in net_cells.items()},
        "network_gap_max_pct_by_cell": {c: s["gap_pct"].get("max") for c, s in net_cells.items()},
        "certified_gap_max_pct": max(certs) if certs else None,
        "certified_gap_within_1pct_share": (sum(c <= 1.0 for c in certs) / len(certs)) if certs else None,
        "served_feasible_share": (
            sum(r["objective"] is not None for r in served_rows) / len(served_rows) if served_rows else None
        ),
        "latency_p50_s_nominal": nominal[len(nominal) // 2] if nominal else None,
        "reference_certified_gap_max_pct": max(
            (r["certified_gap_pct"] for r in refs.values() if r["certified_gap_pct"] is not None), default=None
        ),
        "in_trained_range": {c.name: in_trained_range(c.demand, trained) for c in chosen},
        "trained_range": list(trained),
        "cells": {"network": net_cells, "served": served_cells},
    }
    return out


def before_of(prior: dict, rows: list[dict]) -> dict:
    """The per-cell gaps of an earlier run (``prior``: its robust.json) to stand beside this one's ``rows``; refused
    (:class:`CellError`) unless it answered the same states (cell and seed), so a column compares like with like."""
    mine = {(r["cell"], r["seed"]) for r in rows}
    theirs = {(r["cell"], r["seed"]) for r in prior.get("rows", [])}
    if mine != theirs:
        raise CellError(
            f"--before: that run answered {len(theirs)} states, this one {len(mine)}, "
            f"{len(mine ^ theirs)} of them not in both (expected the same --cells and --states-per-cell)"
        )
    keys = ("served_gap_mean_pct_by_cell", "served_gap_max_pct_by_cell")
    keys += ("network_gap_mean_pct_by_cell", "network_gap_max_pct_by_cell")
    return {"label": prior.get("label"), "models": prior.get("models"), "command": prior.get("command")} | {
        k: prior[k] for k in keys
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m bench.robust", description=__doc__.split("\n\n")[0])
    ap.add_argument("--case", default="beijing")
    ap.add_argument("--states-per-cell", type=int, default=3)
    ap.add_argument("--cells", default=None, help="comma-separated part/demand patterns, e.g. 'early/*,*/x2.5'")
    ap.add_argument(
        "--time-scale", type=float, default=1.0, help="multiplies the controller's budgets (loaded machine)"
    )
    ap.add_argument("--reference-limit", type=float, default=300.0, help="s for each reference MILP (1e-4)")
    ap.add_argument("--closed-loop", action=argparse.BooleanOptionalAction, default=True)
    ap.add_argument("--loop-steps", type=int, default=30)
    ap.add_argument("--loop-milp-limit", type=float, default=60.0, help="s for each step of the MILP controller")
    ap.add_argument("--loop-light", type=float, default=0.5)
    ap.add_argument("--loop-heavy", type=float, default=2.0)
    ap.add_argument("--label", default=None, help="a name for this run in the report (e.g. before, after)")
    ap.add_argument("--out", type=Path, default=RESULTS, help="folder of robust.json, robust.md, robust.png")
    ap.add_argument("--log", type=Path, default=RESULTS / "robust.log")
    ap.add_argument("--cache", type=Path, default=CACHE, help="folder of the cached MILPs (one JSON per state)")
    ap.add_argument(
        "--before",
        type=Path,
        default=None,
        help="robust.json of an earlier run on the same states (e.g. the previous bundle): its gaps per cell go "
        "beside this run's",
    )
    args = ap.parse_args(argv)
    prior = json.loads(args.before.read_text()) if args.before else None  # read first: a bad path fails now

    logging.basicConfig(filename=args.log, level=logging.INFO, format="%(asctime)s %(message)s")
    horizon = 40
    net = load_case(args.case)
    settings = Settings()
    predictor = load_predictor(settings.models_dir, net)
    served = scaled_config(ControlConfig.from_settings(settings), args.time_scale)
    chosen = cells(len(net.lines), args.cells)
    trained = demand_range(predictor.manifest)
    load0, t0 = os.getloadavg(), time.time()
    log.info(
        "start: %d cells x %d states, served %s, models %s, load %s",
        len(chosen),
        args.states_per_cell,
        served,
        predictor.version,
        load0,
    )
    rows, refs = run_cells(
        net, predictor, served, chosen, args.states_per_cell, horizon, args.reference_limit, args.cache
    )
    result = {
        "label": args.label,
        "command": "python -m bench.robust " + " ".join(argv or sys.argv[1:]),
        "models": predictor.version,
        "revision": source_revision(),
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        "loadavg_start": load0,
        "served_config": _config_json(served),
        "time_scale": args.time_scale,
        "reference": {"mip_rel_gap": REFERENCE_GAP, "time_limit_s": args.reference_limit},
        "seeds": "9,000,000 + 1,000 x (10 x part + demand setting) + i; closed loop 9,900,000 on",
        "cache": str(args.cache.resolve().relative_to(REPO))
        if args.cache.resolve().is_relative_to(REPO)
        else args.cache.name,
    }
    result |= summary(rows, refs, chosen, trained)
    if prior is not None:
        result["before"] = before_of(prior, rows)
    if args.closed_loop:
        from tqdm import tqdm

        loops = loop_settings(args.loop_light, args.loop_heavy)
        with tqdm(total=3 * len(loops) * args.loop_steps, desc="closed-loop steps", unit="step") as bar:
            result["closed_loop"] = closed_loop(
                net,
                predictor,
                served,
                loops,
                args.loop_steps,
                horizon,
                args.loop_milp_limit,
                REFERENCE_GAP,
                bar,
                args.cache,
            )
        result["closed_loop_settings"] = {
            "steps": args.loop_steps,
            "milp_time_limit_s": args.loop_milp_limit,
            "milp_mip_rel_gap": REFERENCE_GAP,
        }
        for name, b in result["closed_loop"].items():
            log.info(
                "closed loop %s: milp %.1f, served %.1f (%s %%), network %.1f (%s %%)",
                name,
                b["milp"]["cost"],
                b["served"]["cost"],
                _fmt(b["served"]["gap_to_milp_pct"]),
                b["network"]["cost"],
                _fmt(b["network"]["gap_to_milp_pct"]),
            )
    result["loadavg_end"], result["wall_s"] = os.getloadavg(), time.time() - t0
    result["rows"], result["references"] = rows, refs
    from bench.robust_report import write_reports

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "robust.json").write_text(json.dumps(result, indent=1, default=str))
    write_reports(result, args.out)
    log.info("done in %.0f s", result["wall_s"])
    print(f"wrote {args.out / 'robust.json'}, robust.md, robust.png in {result['wall_s']:.0f} s")
    return 0


def _config_json(cfg: ControlConfig) -> dict:
    return {f.name: getattr(cfg, f.name) for f in fields(cfg) if isinstance(getattr(cfg, f.name), (int, float, bool))}


if __name__ == "__main__":
    raise SystemExit(main())
