"""The robustness benchmark's reports: ``robust.md`` (a table per part of the day x demand cell, the closed loop)
and ``robust.png`` (heat maps of the mean gap per cell, and the closed loop's stage cost over the steps)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bench.robust_cells import PARTS


def _f(x, digits: int = 3) -> str:
    return "-" if x is None else f"{x:.{digits}g}"


def _sources(d: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in sorted(d.items(), key=lambda kv: -kv[1]))


def table(result: dict) -> list[str]:
    net, served = result["cells"]["network"], result["cells"]["served"]
    head = (
        "| cell | in trained range | states | networks alone: mean / max gap % | served: mean / max gap % | "
        "served certified max % | reference certified max % | served latency p50 / max s | answered by (served) "
        "| out of distribution |"
    )
    before = result.get("before")
    if before:
        head += f" networks alone before ({before['models']}): mean / max % | served before: mean / max % |"
    out = [head, "|" + "---|" * (head.count("|") - 1)]
    refs = result.get("references", {})
    for cell, s in served.items():
        n = net.get(cell, {"gap_pct": {}})
        rc = [
            r["certified_gap_pct"]
            for k, r in refs.items()
            if k.split("#")[0] == cell and r["certified_gap_pct"] is not None
        ]
        out.append(
            f"| {cell} | {'yes' if result['in_trained_range'].get(cell) else 'no'} | {s['states']} "
            f"({s['feasible']} feasible) | {_f(n['gap_pct'].get('mean'))} / {_f(n['gap_pct'].get('max'))} | "
            f"{_f(s['gap_pct'].get('mean'))} / {_f(s['gap_pct'].get('max'))} | "
            f"{_f(s['certified_gap_pct'].get('max'))} | {_f(max(rc) if rc else None)} | "
            f"{_f(s['latency_s'].get('p50'))} / {_f(s['latency_s'].get('max'))} | {_sources(s['sources'])} | "
            f"{s['out_of_distribution']} of {s['states']} |"
            + (
                f" {_f(before['network_gap_mean_pct_by_cell'].get(cell))} / "
                f"{_f(before['network_gap_max_pct_by_cell'].get(cell))} | "
                f"{_f(before['served_gap_mean_pct_by_cell'].get(cell))} / "
                f"{_f(before['served_gap_max_pct_by_cell'].get(cell))} |"
                if before
                else ""
            )
        )
    return out


def loop_table(result: dict) -> list[str]:
    loop = result.get("closed_loop")
    if not loop:
        return ["(closed loop not run)"]
    out = [
        "| episode | steps | MILP controller cost | served cost | served vs MILP % | networks alone cost | "
        "networks vs MILP % | served worst step vs MILP's % |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, b in loop.items():
        m, s, n = b["milp"], b["served"], b["network"]
        worst = None
        if len(s["steps"]) == len(m["steps"]) and m["steps"]:
            worst = max(
                (a["stage_cost"] - r["stage_cost"]) / max(abs(r["stage_cost"]), 1e-9) * 100
                for a, r in zip(s["steps"], m["steps"])
            )
        out.append(
            f"| {name} from s0 {b['s0']} | {len(m['steps'])} | {m['cost']:.1f} | {s['cost']:.1f} | "
            f"{_f(s['gap_to_milp_pct'])} | {n['cost']:.1f} | {_f(n['gap_to_milp_pct'])} | {_f(worst)} |"
        )
    return out


def markdown(result: dict) -> str:
    lines = [
        f"# Robustness benchmark{' (' + result['label'] + ')' if result.get('label') else ''}",
        "",
        f"`{result['command']}` at {result['revision']}, models {result['models']}, on {result['cpus']} "
        f"CPUs with load average {', '.join(f'{x:.1f}' for x in result['loadavg_start'])} at the start and "
        f"{', '.join(f'{x:.1f}' for x in result['loadavg_end'])} at the end ({result['wall_s'] / 60:.0f} min); "
        f"time scale {result['time_scale']:g}. Gaps are to the MILP at mip_rel_gap "
        f"{result['reference']['mip_rel_gap']:g} within {result['reference']['time_limit_s']:g} s; "
        f"a reference stopped at its limit is only an incumbent, so a gap below 0 means the answer beat it. "
        f"Trained demand range {result['trained_range']}. Seeds: {result['seeds']}.",
        "",
        f"- served: certified gap max {_f(result['certified_gap_max_pct'])} %, "
        f"share within 1 % {_f(result['certified_gap_within_1pct_share'])}, feasible share "
        f"{_f(result['served_feasible_share'])}, latency p50 at nominal demand "
        f"{_f(result['latency_p50_s_nominal'])} s",
        "",
        "## Cells",
        "",
        *table(result),
        "",
        "## Closed loop",
        "",
    ]
    if result.get("closed_loop_settings"):
        cl = result["closed_loop_settings"]
        lines.append(
            f"{cl['steps']} steps; the MILP controller at mip_rel_gap {cl['milp_mip_rel_gap']:g} within "
            f"{cl['milp_time_limit_s']:g} s a step; costs are the plant's nonlinear stage costs summed."
        )
        lines.append("")
    lines += loop_table(result)
    return "\n".join(lines) + "\n"


def heat(result: dict, setting: str) -> tuple[np.ndarray, list[str], list[str]]:
    """Mean gap % per (part, demand), NaN where not run; rows are the parts, columns the demand settings."""
    cells = result["cells"][setting]
    demands = list(dict.fromkeys(c.split("/")[1] for c in cells))
    parts = [p.name for p in PARTS if any(c.startswith(p.name + "/") for c in cells)]
    a = np.full((len(parts), len(demands)), np.nan)
    for c, s in cells.items():
        p, d = c.split("/")
        if s["gap_pct"].get("mean") is not None:
            a[parts.index(p), demands.index(d)] = s["gap_pct"]["mean"]
    return a, parts, demands


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import SymLogNorm

    loop = result.get("closed_loop") or {}
    rows = 2 if loop else 1
    fig, grid = plt.subplots(rows, 2, figsize=(13, 4.2 * rows), squeeze=False)
    for ax, setting, title in zip(grid[0], ("network", "served"), ("networks alone (polish off)", "as served")):
        a, parts, demands = heat(result, setting)
        im = ax.imshow(np.clip(a, 0, None), cmap="Reds", norm=SymLogNorm(0.1, vmin=0, vmax=max(100, np.nanmax(a))))
        ax.set_xticks(range(len(demands)), demands)
        ax.set_yticks(range(len(parts)), parts)
        for i in range(a.shape[0]):
            for j in range(a.shape[1]):
                ax.text(j, i, "-" if np.isnan(a[i, j]) else f"{a[i, j]:.3g}", ha="center", va="center", fontsize=8)
        ax.set_title(f"mean gap to the MILP %: {title}")
        fig.colorbar(im, ax=ax, shrink=0.8)
    for ax, (name, b) in zip(grid[1] if loop else (), loop.items()):
        for method, color, ls in (("milp", "k", "-"), ("served", "tab:blue", "--"), ("network", "tab:red", ":")):
            costs = [s["stage_cost"] for s in b[method]["steps"]]
            gap = b[method].get("gap_to_milp_pct")
            label = method if gap is None else f"{method} ({gap:+.2f} % episode)"
            ax.plot(range(len(costs)), costs, ls, color=color, label=label)
        ax.set_xlabel("step")
        ax.set_ylabel("stage cost (nonlinear)")
        ax.set_title(f"closed loop, {name} from s0 {b['s0']}")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_reports(result: dict, out: Path) -> None:
    (out / "robust.md").write_text(markdown(result))
    plot(result, out / "robust.png")
