"""Table 2 in the paper's layout with the paper's figures beside ours, and the plots, from evaluation results.

Gap = (cost − cost(I)) / cost(I) × 100 on the realised nonlinear index, per episode (whole-episode cost)
and per step (stage costs at the same step of the same episode).
"""

from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from service.evaluation.methods import PAPER, Method

REFERENCE = "I"


def statistics(results: dict[str, list[dict]]) -> dict[str, dict]:
    """Per method: gap per episode and per step against (I), control time, feasibility and fallback shares."""
    ref = {r["seed"]: r for r in results[REFERENCE]}
    out = {}
    for key, runs in results.items():
        ep_gap, step_gap, times, walls, sources = [], [], [], [], []
        for r in runs:
            base = ref[r["seed"]]
            if not r.get("aborted") and not base.get("aborted"):  # whole-episode costs compare only when complete
                ep_gap.append(100.0 * (r["cost"] - base["cost"]) / base["cost"])
            for a, b in zip(r["steps"], base["steps"]):
                step_gap.append(100.0 * (a["stage_cost"] - b["stage_cost"]) / b["stage_cost"])
            times += [s["cpu"] for s in r["steps"]]
            walls += [s["time"] for s in r["steps"]]
            sources += [s["source"] for s in r["steps"]]
        n = max(len(sources), 1)
        kinds = sorted(set(sources))
        out[key] = {
            "episodes": len(runs), "steps": len(sources),
            "aborted": {r["seed"]: r["aborted"] for r in runs if r.get("aborted")},
            "gap_episode": _summary(ep_gap), "gap_step": _summary(step_gap), "time": _summary(times),
            "wall": _summary(walls),
            "feasible_before_fallback": sum(not s.startswith("fallback") for s in sources) / n,
            "sources": {k: sources.count(k) / n for k in kinds},
            "raw": {"gap_episode": ep_gap, "gap_step": step_gap, "time": times},
        }
    return out


def _summary(xs) -> dict:
    a = np.asarray(xs, float)
    if a.size == 0:
        return {"mean": float("nan"), "max": float("nan"), "std": float("nan")}
    return {"mean": float(a.mean()), "max": float(a.max()), "std": float(a.std())}


def table(stats: dict[str, dict], methods: list[Method]) -> str:
    """Markdown table: ours (per-step gap, as the paper's samples are steps) beside the paper's figures."""
    head = ("| method | gap mean % | gap max % | gap std % | CPU mean s | CPU max s | CPU std s | "
            "feasible before fallback | paper gap mean/max/std % | paper CPU mean/max/std s |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n")
    rows = []
    for m in methods:
        p = PAPER.get(m.key)
        paper = (f"{p[0]:.2f} / {p[1]:.2f} / {p[2]:.2f} | {p[3]:.2f} / {p[4]:.2f} / {p[5]:.2f}" if p else "– | –")
        if m.key not in stats:
            rows.append(f"| {m.label} | not run: {m.unavailable()} | | | | | | | {paper} |")
            continue
        s = stats[m.key]
        g, t = s["gap_step"], s["time"]
        rows.append(f"| {m.label} | {g['mean']:.2f} | {g['max']:.2f} | {g['std']:.2f} | {t['mean']:.3f} | "
                    f"{t['max']:.3f} | {t['std']:.3f} | {100 * s['feasible_before_fallback']:.1f} % | {paper} |")
    return head + "\n".join(rows) + "\n"


def plots(stats: dict[str, dict], results: dict[str, list[dict]], out: Path) -> list[Path]:
    keys = list(stats)
    paths = []
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.boxplot([stats[k]["raw"]["gap_step"] or [np.nan] for k in keys], tick_labels=keys, showfliers=True)
    ax.set_ylabel("gap to (I) per step, %")
    ax.set_title("Optimality gap distribution (nonlinear index)")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "gap_distribution.png"))
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.boxplot([stats[k]["raw"]["time"] or [np.nan] for k in keys], tick_labels=keys)
    ax.set_yscale("log")
    ax.set_ylabel("CPU time per step, s (log)")
    ax.set_title("CPU time per method")
    ax.grid(alpha=0.3, which="both")
    paths.append(_save(fig, out / "cpu_time.png"))
    fig, ax = plt.subplots(figsize=(8, 4))
    seed = results[REFERENCE][0]["seed"]
    for k in keys:
        run = next(r for r in results[k] if r["seed"] == seed)
        ax.plot([s["stage_cost"] for s in run["steps"]], marker=".", label=k)
    ax.set_xlabel("step")
    ax.set_ylabel("realised stage cost")
    ax.set_title(f"Cost along episode seed {seed}")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / "episode_cost.png"))
    return paths


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_report(results: dict[str, list[dict]], methods: list[Method], out: Path, scale: dict) -> Path:
    stats = statistics(results)
    out = Path(out)
    plots(stats, results, out)
    lines = [f"# Closed-loop evaluation ({scale.get('case')})", "",
             "Scale: " + ", ".join(f"{k} {v}" for k, v in scale.items()), "",
             "Gap: per step, against (I), on the realised nonlinear index. Time: CPU time of the control call per "
             "step (process CPU, so other load on the machine does not inflate it; wall time in results.json). Paper: its Table 2 (4745 samples, Gurobi, Xeon; docs/model.md section 10).", "",
             table(stats, methods), "", "Decision sources (share of steps):", ""]
    for k, s in stats.items():
        lines.append(f"- {k}: " + ", ".join(f"{src} {100 * v:.1f} %" for src, v in s["sources"].items()))
    aborted = [(k, seed, why) for k, st in stats.items() for seed, why in st["aborted"].items()]
    if aborted:
        lines += ["", "Episodes ended early because the controller found no schedule (their steps so far count in the "
                  "per-step figures, not in the per-episode ones):", ""]
        lines += [f"- {k}, episode {seed}: {why}" for k, seed, why in aborted]
    lines += ["", "Per-episode gap (whole-episode cost):", ""]
    for k, s in stats.items():
        g = s["gap_episode"]
        lines.append(f"- {k}: mean {g['mean']:.2f} %, max {g['max']:.2f} %, std {g['std']:.2f} %")
    lines += ["", "![gap](gap_distribution.png) ![time](cpu_time.png) ![cost](episode_cost.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    (out / "results.json").write_text(json.dumps({k: {kk: vv for kk, vv in v.items() if kk != "raw"}
                                                  for k, v in stats.items()}, indent=1))
    return path
