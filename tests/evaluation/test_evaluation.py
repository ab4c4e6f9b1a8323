"""A miniature evaluation on the tiny case runs end to end; (I) has zero gap; costs recompute from the plant."""

import importlib.util
import json

import numpy as np
import pytest

from service.evaluation.methods import MINLP_HOPELESS, NO_CASADI, Method
from service.evaluation.report import write_report
from service.evaluation.run import evaluate
from service.mpc.checker import check_plant, planned
from service.mpc.episode import EpisodeSpec, StepOutcome, episode, milp_controller
from service.mpc.results import ControlStatus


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


def test_miniature_evaluation_end_to_end(tiny, tmp_path):
    methods = [Method("I", "(I) benchmark", "milp", 60.0, 1e-4), Method("III", "(III) MILP", "milp", 60.0, 1e-2),
               Method("II", "(II) MINLP", "minlp")]
    results = evaluate("tiny", methods, [1, 2], steps=3, horizon=8, out=tmp_path, progress=False)
    assert set(results) == {"I", "III"}  # II is reported as not run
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


@pytest.mark.skipif(importlib.util.find_spec("casadi") is None, reason=NO_CASADI)
def test_learning_plus_nlp_in_a_miniature_evaluation(tiny, tiny_models, tmp_path):
    models = str(tiny_models)
    vi = Method("VI", "(VI) learning + NLP", "nlp", 60.0, models=models)
    vii = Method("VII", "(VII) learning + LP", "learned", 60.0, models=models)
    methods = [Method("I", "(I) benchmark", "milp", 60.0, 1e-4), vi, vii,
               Method("IV", "(IV) learning + NLP, full state", "nlp", 60.0, models=None)]
    assert methods[-1].unavailable() == "no ensemble manifest at None"
    results = evaluate("tiny", methods, [1], steps=3, horizon=10, out=tmp_path, progress=False)
    assert set(results) == {"I", "VI", "VII"}
    nlp_steps, lp_steps = results["VI"][0]["steps"], results["VII"][0]["steps"]
    assert len(nlp_steps) == 3 and all(s["source"].endswith("+nlp") and s["cpu"] > 0 for s in nlp_steps)
    assert nlp_steps[0]["source"] == lp_steps[0]["source"] + "+nlp"  # the same network answers the same state
    text = write_report(results, methods, tmp_path, {"case": "tiny", "episodes": 1}).read_text()
    assert "| (VI) learning + NLP |" in text and "(IV) learning + NLP, full state | not run:" in text
    # the applied NLP decisions pass the checker in the plant, and the realised cost recomputes
    ep = episode(tiny, vi.controller(tiny), EpisodeSpec.draw(tiny, 1), steps=3, horizon=10)
    assert check_plant(tiny, ep.plant) == []
    assert recompute_cost(tiny, ep.plant) == pytest.approx(ep.cost, rel=1e-9)
    assert ep.cost == pytest.approx(results["VI"][0]["cost"], rel=1e-9)


def test_nonlinear_methods_say_why_they_do_not_run(monkeypatch):
    minlp = Method("II", "(II) MINLP", "minlp")
    assert minlp.unavailable() in (MINLP_HOPELESS, NO_CASADI)
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "casadi" else real(name, *a))
    assert Method("VI", "(VI)", "nlp", models="models").unavailable() == "casadi not installed (pip install '.[nlp]')"
    assert minlp.unavailable() == NO_CASADI


def test_scaling_table_and_plot(tiny, tmp_path):
    from service.evaluation.scaling import scaling
    from service.evaluation.scaling_report import write_scaling

    rows = scaling(tiny, horizons=(6, 10), states=1, time_limit=30)
    assert [r["horizon"] for r in rows] == [6, 10]
    assert rows[0]["cols"] < rows[1]["cols"] and rows[0]["integers"] == 3 * (6 - 2)
    path = write_scaling(rows, tmp_path, {"case": "tiny"})
    assert "| 10 | T1 |" in path.read_text() and (tmp_path / "scaling.png").exists()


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
                return StepOutcome(None, None, None, 0.0, 0.0, ControlStatus.INFEASIBLE, f"no schedule at s0={state.s0}")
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
