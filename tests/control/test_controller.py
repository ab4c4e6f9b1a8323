import itertools

import numpy as np
import pytest

from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.outcome import KEEP_ORDER, MILP, PLANNED_ORDER, SHIFT, ControlStatus
from service.control.predictor import EmptyEnsemble
from service.control.streams import DEFAULT_STREAM
from service.errors import StateError, UsageError
from service.mpc.heuristics import keep_order
from service.mpc.solve import solve_lp
from service.mpc.state import Integers
from tests.control.control_support import HORIZON, FixedPredictor

INFEASIBLE_UNITS = 4  # 4 units on every service of the tiny case exhausts the depot


def feasible(network, state, res):
    from lab.checker import check_window

    assert res.status == ControlStatus.OK and check_window(network, state, res.result) == []
    return True


def test_first_feasible_member_wins(tiny, plant_state):
    ctl = Controller(tiny, FixedPredictor(tiny, [INFEASIBLE_UNITS, 2, 1]))
    res = ctl.decide(plant_state)
    assert feasible(tiny, plant_state, res) and res.source == "network:1" and res.rank == 1
    assert res.networks_tried == 2
    assert [a.source for a in res.attempts] == ["network:0", "network:1"]
    assert res.attempts[0].status == "infeasible" and res.attempts[1].status == "optimal"
    assert res.model_version == "test-fixed"
    assert set(res.timings) == {"validate", "assemble", "reduce", "infer", "solve"}
    cold = solve_lp(tiny, plant_state, keep_order(tiny, HORIZON, 2))
    assert res.objective == pytest.approx(cold.objective, rel=1e-7)


def test_infeasible_prediction_falls_back_to_the_shifted_plan(tiny, plant_state):
    ctl = Controller(tiny, FixedPredictor(tiny, [INFEASIBLE_UNITS]))
    res = ctl.decide(plant_state)
    assert feasible(tiny, plant_state, res) and res.source == SHIFT and res.rank is None
    assert res.attempts[0].status == "infeasible"
    res.decision()  # carries a decision


def test_empty_ensemble_goes_straight_to_the_ladder(tiny, plant_state):
    res = Controller(tiny, EmptyEnsemble()).decide(plant_state)
    assert res.status == ControlStatus.OK and res.networks_tried == 0 and res.source == SHIFT
    assert res.model_version == "none"


def test_ladder_reaches_keep_order_then_milp(tiny, plant_state, monkeypatch):
    import service.control.controller as c

    bad = keep_order(tiny, HORIZON, INFEASIBLE_UNITS)
    monkeypatch.setattr(c, "initial_plan", lambda net, h: bad)
    assert Controller(tiny, EmptyEnsemble()).decide(plant_state).source == KEEP_ORDER
    monkeypatch.setattr(c, "keep_order", lambda net, h: bad)
    res = Controller(tiny, EmptyEnsemble()).decide(plant_state)
    assert res.source == MILP and feasible(tiny, plant_state, res)
    assert [a.source for a in res.attempts] == [SHIFT, KEEP_ORDER, MILP]


def test_infeasible_state_is_a_typed_outcome(tiny, infeasible_state):
    res = Controller(tiny, FixedPredictor(tiny, [1])).decide(infeasible_state)
    assert res.status == ControlStatus.INFEASIBLE and res.result is None and res.source is None
    assert "infeasible" in res.reason
    with pytest.raises(UsageError):
        res.decision()


def test_exhausted_budget_yields_feasible_or_typed_failure(tiny, plant_state):
    ticks = itertools.count(0.0, 0.4)  # every clock read advances 0.4 s
    ctl = Controller(
        tiny,
        FixedPredictor(tiny, [INFEASIBLE_UNITS] * 5),
        ControlConfig.offline(budget_s=1.0, milp_s=1.0),
        clock=lambda: next(ticks),
    )
    res = ctl.decide(plant_state)
    assert res.status == ControlStatus.BUDGET_EXHAUSTED and res.result is None and "budget" in res.reason
    for budget in (1e-9, 1e-3, 0.05):
        res = Controller(tiny, FixedPredictor(tiny, [INFEASIBLE_UNITS] * 3)).decide(plant_state, budget_s=budget)
        assert (res.status == ControlStatus.OK and res.result.status.feasible) or (
            res.status == ControlStatus.BUDGET_EXHAUSTED and res.result is None
        )


def test_parallel_top_k_returns_the_cheapest_feasible(tiny, plant_state):
    units = [3, INFEASIBLE_UNITS, 1, 2]
    ctl = Controller(tiny, FixedPredictor(tiny, units), ControlConfig.offline(top_k=4))
    try:
        res = ctl.decide(plant_state)
    finally:
        ctl.close()
    costs = {u: solve_lp(tiny, plant_state, keep_order(tiny, HORIZON, u)).objective for u in units}
    assert feasible(tiny, plant_state, res) and res.source == "network:2"  # units 1 is the cheapest
    assert res.objective == pytest.approx(min(c for c in costs.values() if c is not None), rel=1e-7)
    assert res.networks_tried == 4 and len(res.attempts) == 4
    # sequential: the first feasible (rank 0) wins even though it is dearer
    assert Controller(tiny, FixedPredictor(tiny, units)).decide(plant_state).source == "network:0"


def test_shift_uses_the_previous_answer_of_the_previous_step(tiny, plant_state):
    from lab.simulation.episode import EpisodeSpec, scenario
    from lab.simulation.plant import Plant

    spec = EpisodeSpec.draw(tiny, 0)  # the plant of plant_state: the next step's state is one it produces
    plant = Plant(tiny, scenario(tiny, spec)[0], spec.s0, spec.depot)
    ctl = Controller(tiny, EmptyEnsemble())
    first = ctl.decide(plant_state)
    plant.apply(first.decision())
    nxt = plant.state(HORIZON)
    prev_units = first.result.integers.units[0]
    second = ctl.decide(nxt)
    if second.source == SHIFT:
        np.testing.assert_array_equal(second.result.integers.units[0][:-1], prev_units[1:])


def test_wrong_shape_prediction_is_skipped(tiny, plant_state):
    ens = FixedPredictor(tiny, [1])
    ens.candidates = [keep_order(tiny, HORIZON + 2, 1)] + ens.candidates
    res = Controller(tiny, ens).decide(plant_state)
    assert res.source == "network:1" and res.attempts[0].status.startswith("error")


def test_broken_predictor_falls_back(tiny, plant_state):
    class Broken(FixedPredictor):
        def predict(self, state):
            raise RuntimeError("boom")

    res = Controller(tiny, Broken(tiny, [1])).decide(plant_state)
    assert res.status == ControlStatus.OK and res.source == SHIFT and res.attempts[0].source == "infer"


def test_a_state_that_does_not_fit_raises(tiny, plant_state):
    import dataclasses

    with pytest.raises(StateError):
        Controller(tiny, EmptyEnsemble()).decide(dataclasses.replace(plant_state, lines=()))


def test_warm_up_keeps_its_basis_but_not_its_plan(tiny, plant_state):
    """The first real request starts warm from the warm-up's LP, but the warm-up is not a previous answer."""
    ctl = Controller(tiny, FixedPredictor(tiny, [2]))
    assert ctl.decide(plant_state, record=False).status == ControlStatus.OK
    warm = ctl.streams.get(DEFAULT_STREAM, HORIZON)
    assert warm.basis is not None and warm.previous is None
    ctl.decide(plant_state, record=False)
    assert ctl.streams.get(DEFAULT_STREAM, HORIZON).basis is warm.basis  # only while there is none
    ctl.decide(plant_state)
    now = ctl.streams.get(DEFAULT_STREAM, HORIZON)
    assert now.previous[0] == plant_state.s0 and now.basis is not warm.basis


def test_a_staged_predictor_is_timed_by_stage(tiny, plant_state):
    """The reduction and the networks are timed apart; a predictor without stages has reduce = 0.

    The clock is a counter (one tick per reading), so the stage of the reduction is exactly one tick."""
    calls = []
    ticks = itertools.count()

    class Staged(FixedPredictor):
        def reduce(self, state):
            calls.append("reduce")
            return np.zeros(3)

        def infer(self, x):
            calls.append("infer")
            return list(self.candidates)

        def predict(self, state):  # not used when the stages exist
            raise AssertionError("predict called")

    res = Controller(tiny, Staged(tiny, [2]), clock=lambda: float(next(ticks))).decide(plant_state)
    assert calls == ["reduce", "infer"] and res.source == "network:0" and res.timings["reduce"] == 1.0
    plain = Controller(tiny, FixedPredictor(tiny, [2])).decide(plant_state)
    assert plain.timings["reduce"] == 0.0 and plain.source == "network:0"


def test_a_member_whose_return_pattern_fails_answers_with_its_units_in_the_planned_order(tiny, plant_state):
    """Far from the training demand a member's order rows are what fail, not its compositions: the scan tries
    each member's units again in the planned train order before the fallback ladder."""
    good = keep_order(tiny, HORIZON, 2)
    wrong_order = Integers(good.units, tuple(np.zeros_like(o) for o in good.order))
    assert solve_lp(tiny, plant_state, wrong_order).status.value == "infeasible"
    predictor = FixedPredictor(tiny, [])
    predictor.candidates = [keep_order(tiny, HORIZON, INFEASIBLE_UNITS), wrong_order]
    res = Controller(tiny, predictor).decide(plant_state)
    assert feasible(tiny, plant_state, res) and res.source == "network:1" + PLANNED_ORDER and res.rank == 1
    # member 0 is in the planned order already: its LP is not solved twice
    assert [a.source for a in res.attempts][:3] == ["network:0", "network:1", "network:1" + PLANNED_ORDER]
    assert res.networks_tried == 2
    assert res.objective == pytest.approx(solve_lp(tiny, plant_state, good).objective, rel=1e-7)
