"""The robustness benchmark's pure parts: the cells (parts of the day x demand, held-out seeds), the demand
multipliers they apply, the aggregation per cell, the heat map's matrix and the time scale of the budgets."""

import numpy as np
import pytest

from bench.robust import before_of, scaled_config, summary
from bench.robust_cells import PARTS, SEED0, CellError, by_cell, cells, demand_settings, gap_pct, in_trained_range
from bench.robust_report import heat, markdown
from service.control.config import ControlConfig


def test_the_grid_is_every_part_by_every_demand_with_disjoint_held_out_seeds():
    grid = cells(3)
    assert len(grid) == len(PARTS) * 6 == 24
    assert [c.name for c in grid[:6]] == [
        "early/x0.25",
        "early/x0.5",
        "early/x1",
        "early/x2.5",
        "early/uneven",
        "early/varying",
    ]
    seeds = [s for c in grid for s in c.seeds(5)]
    assert len(set(seeds)) == len(seeds) and min(seeds) >= SEED0
    assert max(seeds) < 3_000_000 or min(seeds) >= 9_000_000  # clear of every dataset's and selection's seeds
    with pytest.raises(CellError):
        grid[0].seeds(1001)


def test_a_filter_keeps_the_cells_of_its_patterns_and_their_seeds():
    grid = {c.name: c for c in cells(3)}
    kept = cells(3, "early/*,*/x2.5")
    assert {c.name for c in kept} == {n for n in grid if n.startswith("early/") or n.endswith("/x2.5")}
    assert all(c.seeds(2) == grid[c.name].seeds(2) for c in kept)  # a filter does not move a cell's seeds
    for bad in ("early", "dawn/x1", "early/x3"):
        with pytest.raises(CellError):
            cells(3, bad)


def test_window_starts_lie_in_the_part_and_follow_the_seed():
    for c in cells(3):
        s0s = [c.s0(s) for s in c.seeds(20)]
        assert all(c.part.lo <= s < c.part.hi for s in s0s)
        assert s0s == [c.s0(s) for s in c.seeds(20)]


def test_demand_multipliers(beijing):
    lines = len(beijing.lines)
    settings = {d.name: d for d in demand_settings(lines)}
    assert set(settings) == {"x0.25", "x0.5", "x1", "x2.5", "uneven", "varying"}
    flat = settings["x2.5"].scaling(beijing, 10, 20).curve(beijing)
    assert all(np.allclose(c, 2.5) for c in flat)
    uneven = [c[0] for c in settings["uneven"].scaling(beijing, 10, 20).curve(beijing)]
    assert max(uneven) == 2.5 and min(uneven) == 0.25
    vary = settings["varying"].scaling(beijing, 10, 20).curve(beijing)
    assert vary[0][10] == pytest.approx(0.5) and vary[0][30] == pytest.approx(2.5) and vary[0][20] == pytest.approx(1.5)
    assert vary[0][0] == pytest.approx(0.5) and vary[0][-1] == pytest.approx(2.5)  # flat outside the window
    assert vary[1][10] == pytest.approx(2.5) and vary[1][30] == pytest.approx(0.5)  # the second line falls
    with pytest.raises(CellError):
        demand_settings(lines + 1)[0].scaling(beijing, 10, 20)
    assert in_trained_range(settings["x1"], (0.6, 1.6)) and not in_trained_range(settings["uneven"], (0.6, 1.6))
    assert not in_trained_range(settings["x0.5"], (0.6, 1.6))


def row(cell, setting, gap, source, latency, cert=0.1, verdict="in", objective=1.0):
    return {
        "cell": cell,
        "demand": cell.split("/")[1],
        "setting": setting,
        "gap_pct": gap,
        "source": source,
        "latency_s": latency,
        "certified_gap_pct": cert,
        "verdict": verdict,
        "objective": objective,
    }


def test_aggregation_per_cell_and_setting():
    rows = [
        row("early/x1", "served", 0.2, "network:0+polish", 1.0),
        row("early/x1", "served", 0.6, "network:0", 3.0),
        row("early/x1", "network", 2.0, "network:0", 0.5, verdict="out"),
        row("early/x1", "served", None, None, 10.0, cert=None, objective=None, verdict="out"),
        row("peak/x2.5", "served", 1.5, "network:1", 2.0),
    ]
    s = by_cell(rows, "served")
    e = s["early/x1"]
    assert e["states"] == 3 and e["feasible"] == 2 and e["out_of_distribution"] == 1
    assert e["gap_pct"]["mean"] == pytest.approx(0.4) and e["gap_pct"]["max"] == pytest.approx(0.6)
    assert e["latency_s"]["p50"] == pytest.approx(3.0) and e["latency_s"]["max"] == 10.0
    assert e["sources"] == {"network:0+polish": 1, "network:0": 1, "None": 1}
    assert by_cell(rows, "network")["early/x1"]["gap_pct"]["max"] == 2.0 and "peak/x2.5" not in by_cell(rows, "network")
    assert gap_pct(101.0, 100.0) == pytest.approx(1.0) and gap_pct(None, 100.0) is None

    result = {"cells": {"network": by_cell(rows, "network"), "served": s}}
    a, parts, demands = heat(result, "served")
    assert parts == ["early", "peak"] and demands == ["x1", "x2.5"]
    assert a[0, 0] == pytest.approx(0.4) and a[1, 1] == 1.5 and np.isnan(a[0, 1])


def test_the_report_names_every_cell(tmp_path):
    rows = [row("midday/x1", "served", 0.01, "network:0", 1.0), row("midday/x1", "network", 0.3, "network:0", 0.4)]
    result = {
        "label": "before",
        "command": "python -m bench.robust",
        "revision": "abc",
        "models": "m",
        "cpus": 2,
        "loadavg_start": (1.0, 1.0, 1.0),
        "loadavg_end": (2.0, 2.0, 2.0),
        "wall_s": 60.0,
        "time_scale": 1.0,
        "reference": {"mip_rel_gap": 1e-4, "time_limit_s": 60.0},
        "trained_range": [0.6, 1.6],
        "seeds": "s",
        "certified_gap_max_pct": 0.1,
        "certified_gap_within_1pct_share": 1.0,
        "served_feasible_share": 1.0,
        "latency_p50_s_nominal": 1.0,
        "in_trained_range": {"midday/x1": True},
        "cells": {"network": by_cell(rows, "network"), "served": by_cell(rows, "served")},
    }
    text = markdown(result)
    assert "| midday/x1 | yes | 1 (1 feasible) | 0.3 / 0.3 | 0.01 / 0.01 |" in text and "(before)" in text

    prior = {**result, "models": "old", "rows": [dict(r, seed=7) for r in rows]} | summary(rows, {}, [], (1, 1))
    prior["network_gap_mean_pct_by_cell"] = {"midday/x1": 4.0}
    result["before"] = before_of(prior, [dict(r, seed=7) for r in rows])
    line = next(x for x in markdown(result).splitlines() if x.startswith("| midday/x1 |"))
    assert line.endswith("| 4 / 0.3 | 0.01 / 0.01 |") and "networks alone before (old)" in markdown(result)


def test_a_before_run_must_have_answered_the_same_states():
    rows = [dict(row("midday/x1", "served", 0.01, "network:0", 1.0), seed=7)]
    prior = {"rows": [dict(rows[0], seed=8)]} | summary(rows, {}, [], (1, 1))
    with pytest.raises(CellError, match="not in both"):
        before_of(prior, rows)


def test_the_time_scale_multiplies_the_budgets_but_not_the_guard():
    cfg = ControlConfig.served(budget_s=10.0, milp_s=5.0, polish_s=5.0)
    scaled = scaled_config(cfg, 3.0)
    assert (scaled.budget_s, scaled.milp_s, scaled.polish_s) == (30.0, 15.0, 15.0)
    assert scaled.polish_guard_s == cfg.polish_guard_s and scaled.polish_mip_gap == cfg.polish_mip_gap
    assert scaled_config(cfg, 1.0) is cfg
