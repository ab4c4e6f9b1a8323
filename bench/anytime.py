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

from service.mpc.episode import EpisodeSpec, scenario
from service.mpc.plant import Plant
from service.mpc.solve import solve_milp
from service.mpc.state import MpcState
from service.network.case import Network, load_case

RESULTS = Path(__file__).parent / "results"
SEED0 = 900_000
# Parts of the day by platform-0 window start (Beijing: s0 = 30 is about 06:04, 77 about 09:12, 124 about 12:20).
PARTS = (("morning", 30, 77), ("midday", 77, 124), ("afternoon", 124, 170))


def part_of(s0: int) -> str | None:
    return next((name for name, lo, hi in PARTS if lo <= s0 < hi), None)


def held_out_states(net: Network, per_part: int, horizon: int = 40) -> list[tuple[str, int, MpcState]]:
    """``(part, seed, state)``: the first ``per_part`` drawn episode starts of each part of the day."""
    out: list[tuple[str, int, MpcState]] = []
    count = {name: 0 for name, _, _ in PARTS}
    seed = SEED0
    while min(count.values()) < per_part:
        spec = EpisodeSpec.draw(net, seed)
        part = part_of(spec.s0)
        if part is not None and count[part] < per_part:
            realised, _ = scenario(net, spec)
            out.append((part, seed, Plant(net, realised, spec.s0, spec.depot).state(horizon)))
            count[part] += 1
        seed += 1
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
        if key in cache and cache[key]["digest"] == dg:
            continue
        t = time.perf_counter()
        res = solve_milp(net, state, time_limit, 1e-4)
        cache[key] = {"part": part, "s0": state.s0, "digest": dg, "status": res.status.value,
                      "objective": res.objective, "bound": res.bound, "mip_gap": res.mip_gap,
                      "time_s": time.perf_counter() - t, "nodes": res.nodes, "time_limit_s": time_limit}
        save(path, cache)
        print(f"reference seed={seed} s0={state.s0} {part}: {res.status.value} {res.objective} "
              f"gap {res.mip_gap} in {cache[key]['time_s']:.1f} s", flush=True)
    return cache


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--case", default="beijing")
    ap.add_argument("--per-part", type=int, default=10)
    ap.add_argument("--reference-limit", type=float, default=1800.0)
    ap.add_argument("--references-only", action="store_true")
    ap.add_argument("--polish", type=float, nargs="+", default=[0.0, 2.0, 5.0, 10.0])
    ap.add_argument("--out", type=Path, default=RESULTS / "anytime.json")
    args = ap.parse_args()
    net = load_case(args.case)
    states = held_out_states(net, args.per_part)
    print(f"{len(states)} states: s0 = {[s.s0 for _, _, s in states]}", flush=True)
    refs = references(net, states, RESULTS / "anytime-reference.json", args.reference_limit)
    if args.references_only:
        return 0
    from bench.anytime_runs import run_all

    return run_all(net, states, refs, args, platform.platform())


if __name__ == "__main__":
    sys.exit(main())
