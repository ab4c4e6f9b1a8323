"""A miniature evaluation on the tiny case runs end to end; (I) has zero gap; costs recompute from the plant."""

import importlib.util
import json

import numpy as np
import pytest

from lab.checker import check_plant, planned
from lab.evaluation.methods import NO_CASADI, NO_SCIP, Method, benchmark_method
from lab.evaluation.report import write_report
from lab.evaluation.run import collect, episode_job, evaluate
from lab.simulation.episode import EpisodeSpec, StepOutcome, episode, milp_controller
from service.control.outcome import ControlStatus


def recompute_cost(network, plant) -> float:
    """Nonlinear index of every decided service from the plant's records and the checker's own timetable."""
    w, total = network.cost, 0.0
    for m, ln in enumerate(network.lines):
        rec = plant.records[m]
        dpre, _ = planned(network, m, rec.departure.shape[1])
        p, j = np.nonzero(rec.applied)
        d = rec.departure[p, j]
        left = rec.before[p, j] - rec.boarded[p, j]
        units = np.where(p < ln.platforms - 1, rec.units[p, j], 0)
        total += w.w1 * (rec.waiting[p, j] * (d - dpre[p, j]) + left * (dpre[p, j + 1] - d)).sum()
        total += w.w2 * (units * ln.energy[p]).sum()
    return float(total)


def test_realised_cost_recomputes_from_the_trajectory(tiny):
    ep = episode(tiny, milp_controller(tiny), EpisodeSpec.draw(tiny, 4), steps=5, horizon=8)
    assert check_plant(tiny, ep.plant) == []
    assert recompute_cost(tiny, ep.plant) == pytest.approx(ep.cost, rel=1e-9)


def test_miniature_evaluation_end_to_end(tiny, tmp_path, monkeypatch):
    methods = [
        Method("I", "(I) benchmark", "milp", 60.0, 1e-4),
        Method("III", "(III) MILP", "milp", 60.0, 1e-2),
        Method("II", "(II) MINLP", "minlp", node_limit=50),
    ]
    # II runs where pyscipopt and casadi are installed, and is reported as not run where they are not
    monkeypatch.setattr(Method, "unavailable", lambda self: "not here" if self.key == "II" else None)
    results = evaluate("tiny", methods, [1, 2], steps=3, horizon=8, out=tmp_path, progress=False)
    assert set(results) == {"I", "III"}
    path = write_report(results, methods, tmp_path, {"case": "tiny", "episodes": 2})
    text = path.read_text()
    assert "(II) MINLP | not run:" in text and "| (I) benchmark | 0.00 | 0.00 | 0.00 |" in text
    stats = json.loads((tmp_path / "results.json").read_text())
    assert stats["I"]["gap_episode"] == {"mean": 0.0, "max": 0.0, "std": 0.0}
    assert stats["III"]["steps"] == 6
    steps = [s for runs in results.values() for r in runs for s in r["steps"]]
    assert all(0 < s["cpu"] for s in steps)  # CPU time of the control call, kept beside its wall time
    assert stats["I"]["time"]["mean"] == pytest.approx(sum(s["cpu"] for s in steps[:6]) / 6)
    for png in ("gap_distribution.png", "cpu_time.png", "episode_cost.png"):
        assert (tmp_path / png).stat().st_size > 5_000
    # resume: a second call runs nothing new and returns the same results
    again = evaluate("tiny", methods, [1, 2], steps=3, horizon=8, out=tmp_path, progress=False)
    assert again == results
    # a finished job leaves no partial file; the report-only view reads the same results
    assert not list((tmp_path / "runs").glob("*.partial.json"))
    assert collect(tmp_path, methods, [1, 2], partial=True) == results


@pytest.mark.skipif(importlib.util.find_spec("casadi") is None, reason=NO_CASADI)
def test_learning_plus_nlp_in_a_miniature_evaluation(tiny, tiny_models, tmp_path):
    models = str(tiny_models)
    vi = Method("VI", "(VI) learning + NLP", "nlp", 60.0, models=models)
    vii = Method("VII", "(VII) learning + LP", "learned", 60.0, models=models)
    methods = [
        Method("I", "(I) benchmark", "milp", 60.0, 1e-4),
        vi,
        vii,
        Method("IV", "(IV) learning + NLP, full state", "nlp", 60.0, models=None),
    ]
    assert methods[-1].unavailable() == "no ensemble manifest at None"
    results = evaluate("tiny", methods, [1], steps=3, horizon=10, out=tmp_path, progress=False)
    assert set(results) == {"I", "VI", "VII"}
    nlp_steps, lp_steps = results["VI"][0]["steps"], results["VII"][0]["steps"]
    nlp_kinds = ("+nlp", "+nlp:projected", "+lp:kept")  # Ipopt's point, projected, or the LP's (no worse)
    assert len(nlp_steps) == 3 and all(s["source"].endswith(nlp_kinds) and s["cpu"] > 0 for s in nlp_steps)
    assert nlp_steps[0]["source"].startswith(lp_steps[0]["source"] + "+")  # the same network answers the same state
    text = write_report(results, methods, tmp_path, {"case": "tiny", "episodes": 1}).read_text()
    assert "| (VI) learning + NLP |" in text and "(IV) learning + NLP, full state | not run:" in text
    # the applied NLP decisions pass the checker in the plant, and the realised cost recomputes
    ep = episode(tiny, vi.controller(tiny), EpisodeSpec.draw(tiny, 1), steps=3, horizon=10)
    assert check_plant(tiny, ep.plant) == []
    assert recompute_cost(tiny, ep.plant) == pytest.approx(ep.cost, rel=1e-9)
    assert ep.cost == pytest.approx(results["VI"][0]["cost"], rel=1e-9)


def test_nonlinear_methods_say_why_they_do_not_run(monkeypatch):
    minlp = Method("II", "(II) MINLP", "minlp")
    best = benchmark_method("best-known")
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyscipopt" else real(name, *a))
    if real("casadi") is not None:
        assert minlp.unavailable() == NO_SCIP and best.unavailable() == NO_SCIP
    assert benchmark_method("milp-linear").unavailable() is None
    assert benchmark_method("best-known", minlp_limit=0.0).unavailable() in (None, NO_CASADI)  # SCIP left out
    assert "MINLP off" in benchmark_method("best-known", minlp_limit=0.0).label
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "casadi" else real(name, *a))
    assert Method("VI", "(VI)", "nlp", models="models").unavailable() == "casadi not installed (pip install '.[nlp]')"
    assert minlp.unavailable() == NO_CASADI and best.unavailable() == NO_CASADI
    with pytest.raises(ValueError, match="benchmark: bad value"):
        benchmark_method("linear")


@pytest.mark.skipif(
    importlib.util.find_spec("pyscipopt") is None or importlib.util.find_spec("casadi") is None,
    reason=NO_SCIP + " or " + NO_CASADI,
)
def test_best_known_benchmark_in_a_miniature_evaluation(tiny, tmp_path):
    """(I) best-known and (II) run in closed loop; (I)'s winner per step is recorded; a directory of one (I)
    definition refuses to resume with the other; (I) may run fewer episodes than the others."""
    best = Method("I", "(I) best known", "best-known", 60.0, 1e-4, minlp_limit=60.0, node_limit=100)
    methods = [
        best,
        Method("II", "(II) MINLP", "minlp", 60.0, node_limit=100),
        Method("III", "(III) MILP", "milp", 60.0, 1e-2),
    ]
    results = evaluate("tiny", methods[:1], [1], steps=2, horizon=8, out=tmp_path, progress=False) | evaluate(
        "tiny", methods[1:], [1, 2], steps=2, horizon=8, out=tmp_path, progress=False
    )
    assert all(s["source"] in ("best:milp", "best:milp+nlp", "best:minlp") for s in results["I"][0]["steps"])
    assert all(s["source"] in ("minlp", "minlp:projected", "milp") for r in results["II"] for s in r["steps"])
    text = write_report(results, methods, tmp_path, {"case": "tiny"}).read_text()
    assert "Benchmark (I): (I) best known." in text and "best:" in text
    stats = json.loads((tmp_path / "results.json").read_text())
    assert stats["III"]["steps"] == 4 and stats["III"]["steps_compared"] == 2  # only episode 1 has an (I)
    with pytest.raises(ValueError, match="another definition of I"):
        evaluate("tiny", [benchmark_method("milp-linear", 60.0)], [1], steps=2, horizon=8, out=tmp_path, progress=False)


def test_scaling_table_and_plot(tiny, tmp_path):
    from lab.evaluation.scaling import scaling
    from lab.evaluation.scaling_report import write_scaling

    rows = scaling(tiny, horizons=(6, 10), states=1, time_limit=30)
    assert [r["horizon"] for r in rows] == [6, 10]
    assert rows[0]["cols"] < rows[1]["cols"] and rows[0]["integers"] == 3 * (6 - 2)
    path = write_scaling(rows, tmp_path, {"case": "tiny"})
    assert "| 10 | T1 |" in path.read_text() and (tmp_path / "scaling.png").exists()


def test_an_unfinished_episode_keeps_its_steps_in_a_partial_file(tiny, tmp_path, monkeypatch):
    """A job stopped mid-episode (here: killed after its second step) leaves its steps for --report-only."""
    from dataclasses import asdict

    import lab.evaluation.run as run

    real = run.episode

    def stopped_after_two(network, controller, spec, steps, horizon, forecast, on_step, scaling=None):
        calls = []

        def step(rec):
            on_step(rec)
            calls.append(rec)
            if len(calls) == 2:
                raise KeyboardInterrupt  # the run is stopped from outside, not by the controller

        return real(network, controller, spec, steps, horizon, forecast, on_step=step, scaling=scaling)

    monkeypatch.setattr(run, "episode", stopped_after_two)
    method = Method("III", "(III) MILP", "milp", 60.0, 1e-2)
    (tmp_path / "runs").mkdir()
    partial = tmp_path / "runs" / "III-1.partial.json"
    with pytest.raises(KeyboardInterrupt):
        episode_job((asdict(method), "tiny", 1, 4, 8, str(partial)))
    found = collect(tmp_path, [method], [1], partial=True)["III"][0]
    assert len(found["steps"]) == 2 and found["aborted"] == "unfinished when the run stopped"
    assert collect(tmp_path, [method], [1]) == {}  # without partial, only finished runs


def test_restrict_keeps_only_links_between_kept_lines(beijing):
    from service.network.case import restrict

    one = restrict(beijing, ["L13"])
    assert [ln.code for ln in one.lines] == ["L13"] and one.transfers == ()
    two = restrict(beijing, ["LC", "L13"])
    assert {(t.line, t.src_line) for t in two.transfers} == {(0, 1), (1, 0)}


def test_an_episode_without_a_schedule_is_kept_and_reported(tiny, tmp_path, monkeypatch):
    """A controller that finds no schedule ends its episode; the other jobs and the report still come out."""
    real = Method.controller

    def failing_on_third_step(self, network):
        inner, calls = real(self, network), []

        def control(state):
            calls.append(state.s0)
            if self.key == "III" and len(calls) == 3:
                return StepOutcome(
                    None, None, None, 0.0, 0.0, ControlStatus.INFEASIBLE, f"no schedule at s0={state.s0}"
                )
            return inner(state)

        return control

    monkeypatch.setattr(Method, "controller", failing_on_third_step)
    methods = [Method("I", "(I) benchmark", "milp", 60.0, 1e-4), Method("III", "(III) MILP", "milp", 60.0, 1e-2)]
    results = evaluate("tiny", methods, [1, 2], steps=4, horizon=8, out=tmp_path, progress=False)
    assert [len(r["steps"]) for r in results["III"]] == [2, 2] and all(r["aborted"] for r in results["III"])
    assert results["III"][0]["cost"] == pytest.approx(sum(s["stage_cost"] for s in results["III"][0]["steps"]))
    text = write_report(results, methods, tmp_path, {"case": "tiny"}).read_text()
    assert "III, episode 1: no schedule at s0=" in text
    stats = json.loads((tmp_path / "results.json").read_text())
    assert stats["III"]["steps"] == 4 and np.isnan(stats["III"]["gap_episode"]["mean"])


def test_an_evaluation_under_scaled_demand_scales_plant_and_forecast(tiny, tmp_path):
    """The same seed under twice the demand serves more passengers: the realised cost moves, and the run records
    the demand so that a resumed run under another demand is refused."""
    from lab.evaluation.run import DemandSetting

    methods = [Method("I", "(I) benchmark", "milp", 60.0, 1e-4)]
    nominal = evaluate("tiny", methods, [1], steps=2, horizon=8, out=tmp_path / "n", progress=False)
    double = evaluate(
        "tiny",
        methods,
        [1],
        steps=2,
        horizon=8,
        out=tmp_path / "d",
        progress=False,
        demand=DemandSetting("constant", 2.0, 2.0),
    )
    assert nominal["I"][0]["demand"]["mode"] == "nominal" and double["I"][0]["demand"]["low"] == 2.0
    assert double["I"][0]["cost"] != pytest.approx(nominal["I"][0]["cost"], rel=1e-6)
    with pytest.raises(ValueError, match="a run under demand"):
        evaluate("tiny", methods, [1], steps=2, horizon=8, out=tmp_path / "d", progress=False)
    with pytest.raises(ValueError, match="demand: bad value"):
        DemandSetting("double")


def test_the_report_gives_each_part_of_the_day_its_own_rows(tiny, tmp_path):
    """Steps are grouped by their own window start; a bin's figures are those of its steps only."""
    from lab.evaluation.report import in_bin

    methods = [Method("I", "(I) benchmark", "milp", 60.0, 1e-4), Method("III", "(III) MILP", "milp", 60.0, 1e-2)]
    results = evaluate("tiny", methods, [1, 2], steps=3, horizon=8, out=tmp_path, progress=False)
    s0s = sorted({st["s0"] for r in results["I"] for st in r["steps"]})
    cut = s0s[len(s0s) // 2]
    bins = [(0, cut), (cut, 10_000)]
    low, high = in_bin(results, *bins[0]), in_bin(results, *bins[1])
    for key in ("I", "III"):
        n = sum(len(r["steps"]) for r in results[key])
        assert sum(len(r["steps"]) for r in low.get(key, [])) + sum(len(r["steps"]) for r in high[key]) == n
        assert all(st["s0"] >= cut for r in high[key] for st in r["steps"])
    text = write_report(results, methods, tmp_path, {"case": "tiny"}, bins).read_text()
    assert "By part of the day" in text and f"| {cut}-9999 | III |" in text
    # a part of the day no episode reached (e.g. a setting run on fewer bins than reported) has no rows, no error
    write_report(results, methods, tmp_path, {"case": "tiny"}, bins + [(10_000, 20_000)])


def test_a_learned_method_gets_an_open_loop_gap_on_every_step(tiny, tiny_models, tmp_path):
    """The MILP on the state the controller saw, started from its integers: never worse than the controller's
    plan, its bound below both, and the report's table per part of the day and its plot show the gaps."""
    vii = Method("VII", "(VII) learning + LP", "learned", 60.0, models=str(tiny_models), reference_limit=30.0)
    methods = [Method("I", "(I) benchmark", "milp", 60.0, 1e-4), vii]
    results = evaluate("tiny", methods, [1, 2], steps=3, horizon=10, out=tmp_path, progress=False)
    steps = [s for r in results["VII"] for s in r["steps"]]
    assert len(steps) == 6 and all("open_loop" in s for s in steps)
    assert not any("open_loop" in s for r in results["I"] for s in r["steps"])
    for s in steps:
        ref = s["open_loop"]
        assert ref["ours"] == s["objective"]
        assert ref["objective"] <= ref["ours"] * (1 + 1e-9) and ref["gap_pct"] >= -1e-7
        assert ref["bound"] <= ref["objective"] * (1 + 1e-9) and ref["bound_gap_pct"] >= ref["gap_pct"] - 1e-9
        assert -1e-9 <= ref["certified_gap_pct"] <= 100 * 1e-4 + 1e-9  # the tiny MILP closes to 1e-4
    s0s = sorted({st["s0"] for r in results["I"] for st in r["steps"]})
    bins = [(0, s0s[len(s0s) // 2]), (s0s[len(s0s) // 2], 10_000)]
    text = write_report(results, methods, tmp_path, {"case": "tiny"}, bins).read_text()
    stats = json.loads((tmp_path / "results.json").read_text())
    assert stats["VII"]["open_loop"]["steps"] == 6 and "open_loop" not in stats["I"]
    assert "Open-loop gap (linear index)" in text and "| VII | " in text
    assert (tmp_path / "gap_by_part_of_day.png").stat().st_size > 5_000
    with pytest.raises(ValueError, match="learned \\+ LP methods only"):
        Method("III", "(III) MILP", "milp", reference_limit=10.0)


def test_the_first_step_gap_is_where_a_method_and_the_benchmark_control_the_same_state():
    """A step is an episode's first when its window start is the episode's: the split is a partition of the
    paired steps, and binning (which keeps later steps of an episode in a later bin) does not make one first."""
    from lab.evaluation.report import by_bin, statistics

    def run(seed, s0, costs):
        return {
            "seed": seed,
            "s0": s0,
            "cost": sum(costs),
            "aborted": False,
            "steps": [
                {"s0": s0 + k, "stage_cost": c, "cpu": 0.1, "time": 0.1, "source": "network:0"}
                for k, c in enumerate(costs)
            ],
        }

    results = {
        "I": [run(1, 10, [100, 100, 100]), run(2, 18, [200, 200])],
        "VII": [run(1, 10, [104, 101, 100]), run(2, 18, [210, 198])],
    }
    st = statistics(results)["VII"]
    assert st["steps_first"] == 2 and st["steps_compared"] == 5
    assert st["gap_step_first"]["mean"] == pytest.approx((4 + 5) / 2) and st["gap_step_first"]["max"] == pytest.approx(
        5
    )
    assert st["gap_step_later"]["mean"] == pytest.approx((1 + 0 - 1) / 3)
    early, late = by_bin(results, [(10, 12), (12, 20)], ["VII"])
    assert (early.first_steps, early.first_mean, early.later_mean) == (1, pytest.approx(4), pytest.approx(1))
    assert (late.steps, late.first_steps, late.first_max) == (3, 1, pytest.approx(5))  # s0 12 of episode 1 is its third
    assert late.later_mean == pytest.approx((0 - 1) / 2)
    legacy = {k: [{key: v for key, v in r.items() if key != "s0"} for r in runs] for k, runs in results.items()}
    split = [(f.steps, f.first_steps, f.first_mean, f.later_mean) for f in (early, late)]
    assert [
        (f.steps, f.first_steps, f.first_mean, f.later_mean)  # runs without s0 start at their first step
        for f in by_bin(legacy, [(10, 12), (12, 20)], ["VII"])
    ] == split


def test_a_row_names_every_target_it_misses_with_its_figure():
    """The open-loop targets hold only inside the trained demand range; closed loop and feasibility everywhere."""
    from lab.evaluation.daypart import Targets, misses
    from lab.evaluation.report import BinFigures

    good = BinFigures("VII", "30-59", 10, 0.1, 1.5, 0.05, 0.5, 0.01, 1.0, 0.1)
    assert misses(good, Targets(), open_loop_held=True) == []
    bad = BinFigures("VII", "140-169", 10, 0.25, 2.5, 0.2, 3.0, 0.01, 0.99, 0.1)
    assert misses(bad, Targets(), open_loop_held=False) == [
        "closed mean 0.250 > 0.2",
        "closed max 2.500 > 2",
        "feasible 99.0 % < 99.5 %",
    ]
    assert misses(bad, Targets(), open_loop_held=True)[2:4] == ["open mean 0.200 > 0.1", "open max 3.000 > 1"]
    unmeasured = BinFigures("VII", "30-59", 10, 0.1, 1.5, float("nan"), float("nan"), float("nan"), 1.0, 0.1)
    assert misses(unmeasured, Targets(), open_loop_held=True) == ["open loop not measured"]
    assert misses(unmeasured, Targets(), open_loop_held=False) == []


def test_the_summary_across_demand_settings_has_every_setting_and_bin(tiny, tiny_models, tmp_path, monkeypatch):
    """`python -m lab evaluate --report-only --settings` reports each setting's directory and one table across them,
    whose rows hold every step of the served controller once."""
    from lab.__main__ import parser
    from lab.evaluation.run import DemandSetting
    from lab.simulation.episode import seeds_by_bin
    from service.cli import run

    bins = [(0, 20), (20, 200)]
    seeds = seeds_by_bin(tiny, 1000, 1, bins)
    methods = [
        Method("I", "(I) benchmark", "milp", 60.0, 1e-4),
        Method("VII", "(VII) learning + LP", "learned", 60.0, models=str(tiny_models), reference_limit=30.0),
        Method("VII-served", "(VII) as served", "learned", 60.0, models=str(tiny_models), polish_s=1.0),
    ]
    for name, demand in (("nominal", DemandSetting()), ("edge", DemandSetting("constant", 1.5, 1.5))):
        evaluate("tiny", methods, seeds, steps=2, horizon=10, out=tmp_path / name, progress=False, demand=demand)
    args = [
        "evaluate",
        "--report-only",
        "--case",
        "tiny",
        "--s0-bins",
        "0:20,20:200",
        "--episodes",
        "1",
        "--seed",
        "1000",
        "--horizon",
        "10",
        "--steps",
        "2",
        "--benchmark",
        "milp-linear",
        "--methods",
        "I,VII,VII-served",
        "--models",
        str(tiny_models),
        "--open-loop-limit",
        "30",
        "--settings",
        "nominal,edge",
        "--open-loop-targets",
        "nominal",
        "--out",
        str(tmp_path),
    ]
    assert run(parser(), args) == 0
    text = (tmp_path / "report.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| VII | [")]
    assert len(rows) == 4 and {r.split("|")[3].strip() for r in rows} == {"0-19", "20-199"}
    served = [line for line in text.splitlines() if line.startswith("| VII-served | [")]
    assert len(served) == 4 and all(r.split("|")[7].strip() == "nan" for r in served)  # no open loop asked for
    assert "Steps in all: 16." in text and "demand constant 1.5-1.5" in (tmp_path / "edge" / "report.md").read_text()
    split = [line.split("|") for line in text.splitlines() if line.startswith("| VII | nominal |")]
    assert sum(int(r[4]) for r in split) == len(seeds)  # every episode has one first step
    assert sum(int(r[4]) + int(r[7]) for r in split) == 4  # and the split holds every step once
    assert (tmp_path / "targets_by_part_of_day.png").stat().st_size > 5_000
    more = ["2" if i and args[i - 1] == "--episodes" else a for i, a in enumerate(args)]
    assert run(parser(), more) == 0  # a larger --episodes than ran: each report counts the episodes its setting holds
    assert json.loads((tmp_path / "edge" / "scale.json").read_text())["episodes"] == len(seeds) == 2
    assert "Steps in all: 16." in (tmp_path / "report.md").read_text()
    with pytest.raises(SystemExit, match="--settings goes with --report-only"):
        run(parser(), [a for a in args if a != "--report-only"])
