"""Plans from the state's own demand: they keep every rule, follow the demand, and the scan answers with them."""

import dataclasses

import numpy as np
import pytest

from lab.checker import check_window
from lab.simulation.episode import EpisodeSpec, scenario
from lab.simulation.plant import Plant
from service.control.candidates import (
    PREVIOUS,
    demand_candidates,
    fewest_units,
    line_units,
    member_plans,
    own_plans,
)
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.outcome import FALLBACK, PLANNED_ORDER, SHIFT, ControlStatus
from service.control.predictor import EmptyEnsemble
from service.inference.labels import check
from service.mpc.heuristics import keep_order
from service.mpc.solve import LpSession
from service.mpc.state import Integers
from service.network.demand import DemandScaling
from tests.conftest import plant_for
from tests.control.control_support import FixedPredictor

H = 10


def scaled_state(network, seed: int, factor: float, horizon: int, s0: int | None = None):
    spec = EpisodeSpec.draw(network, seed)
    if s0 is not None:
        spec = EpisodeSpec(seed, s0, spec.depot)
    realised, _ = scenario(network, spec, scaling=DemandScaling(np.full((len(network.lines), 1), factor), 40))
    return Plant(network, realised, spec.s0, spec.depot).state(horizon)


def with_rates(state, factor: float, waiting: float | None = None):
    lines = tuple(
        dataclasses.replace(
            ls,
            rates=np.asarray(ls.rates) * factor,
            waiting=np.asarray(ls.waiting) * factor
            if waiting is None
            else np.full_like(np.asarray(ls.waiting, float), waiting),
        )
        for ls in state.lines
    )
    return dataclasses.replace(state, lines=lines)


@pytest.mark.parametrize(
    "case, seed, factor, horizon",
    [("tiny", 1, 1.0, H), ("tiny", 2, 3.0, H), ("beijing", 7, 1.0, 40), ("beijing", 900000, 0.5, 40)],
)
def test_every_demand_plan_keeps_every_rule(request, case, seed, factor, horizon):
    """Integer rules (range, order rows, FIFO) on every plan; the schedule of every feasible one passes the
    independent checker (times, capacity, the depot ledger)."""
    net = request.getfixturevalue(case)
    state = scaled_state(net, seed, factor, horizon, s0=34 if case == "beijing" and factor != 1.0 else None)
    found = demand_candidates(net, state)
    assert len({c.name for c in found}) == len(found) >= 2
    session = LpSession(net, state)
    feasible = 0
    for c in found:
        K = horizon - 2
        assert all(np.asarray(u).shape == (K,) for u in c.integers.units)
        assert check(net, c.integers) == [], c.name
        res = session.solve(c.integers)
        if res.status.feasible:
            feasible += 1
            assert check_window(net, state, res) == [], c.name
    assert feasible >= 2


def test_the_fewest_units_follow_the_demand(beijing, beijing_state):
    ops = beijing.operations
    empty = with_rates(beijing_state, 0.0, waiting=0.0)
    assert all((u == ops.units_min).all() for u in fewest_units(beijing, empty))
    assert all((u == ops.units_min).all() for u in line_units(beijing, empty))
    crowd = with_rates(beijing_state, 50.0)  # the last runs of a line may meet almost nobody inside the window
    assert np.mean(np.concatenate(fewest_units(beijing, crowd)) == ops.units_max) > 0.9
    assert all((u == ops.units_max).all() for u in line_units(beijing, crowd))
    light, nominal, heavy = (fewest_units(beijing, with_rates(beijing_state, x)) for x in (0.5, 1.0, 2.0))
    for a, b, c in zip(light, nominal, heavy):
        assert (a <= b).all() and (b <= c).all()
    assert sum(int(c.sum()) for c in heavy) > sum(int(a.sum()) for a in light)
    low, high = fewest_units(beijing, beijing_state, 0.75), fewest_units(beijing, beijing_state, 1.25)
    assert all((a <= b).all() for a, b in zip(low, high))


def test_the_shifted_previous_plan_is_checked_only_for_the_next_state_or_the_same(tiny, plant_state):
    prev = demand_candidates(tiny, plant_state)[0].integers
    names = lambda previous: [c.name for c in own_plans(tiny, plant_state, previous)]  # noqa: E731
    assert names((plant_state.s0 - 1, prev))[0] == PREVIOUS
    same = own_plans(tiny, plant_state, (plant_state.s0, prev))[0]
    assert same.name == PREVIOUS and same.integers is prev
    assert PREVIOUS not in names(None) and PREVIOUS not in names((plant_state.s0 - 5, prev))


def test_the_scan_answers_with_a_cheaper_demand_plan_and_says_so(tiny):
    """A network whose plan is dear at this demand: a demand-built plan is cheaper and the answer names it."""
    state = with_rates(plant_for(tiny, 1).state(H), 3.0)
    ens = FixedPredictor(tiny, [1], H)  # the fewest units everywhere: the triple demand is left on the platforms
    cfg = dict(polish_s=5.0, polish_mip_gap=1e-9, polish_descent_share=0.0, polish_max_s=0.0)
    off = Controller(tiny, ens, ControlConfig.offline(own_plans=False, **cfg)).decide(state)
    on = Controller(tiny, ens, ControlConfig.offline(**cfg)).decide(state)
    assert off.status == on.status == ControlStatus.OK
    assert off.source.startswith("network:0")
    own = {c.name for c in demand_candidates(tiny, state)}
    assert on.source.split("+")[0] in own and on.rank is None
    checked = [a for a in on.attempts if a.source in own]
    assert checked and all(a.objective is None or a.objective >= 0 for a in checked)
    learned = next(a for a in on.attempts if a.source == "network:0")
    assert min(a.objective for a in checked if a.objective is not None) < learned.objective
    assert on.objective <= off.objective * (1 + 1e-6)


def test_in_closed_loop_the_previous_plan_is_scanned_and_the_plant_stays_within_the_rules(tiny):
    """Three steps of the tiny plant at triple demand with the served pipeline: from the second step on the scan
    checks the stream's shifted previous plan, and the applied decisions keep every rule of the plant."""
    from lab.checker import check_plant

    spec = EpisodeSpec.draw(tiny, 4)
    realised, _ = scenario(tiny, spec, scaling=DemandScaling(np.full((1, 1), 3.0), 40))
    plant = Plant(tiny, realised, spec.s0, spec.depot)
    ctl = Controller(
        tiny, FixedPredictor(tiny, [1], H), ControlConfig.offline(polish_s=5.0, polish_mip_gap=1e-9, certify=True)
    )
    scanned = []
    for _ in range(3):
        res = ctl.decide(plant.state(H))
        assert res.status == ControlStatus.OK
        scanned.append(any(a.source == PREVIOUS for a in res.attempts))
        plant.apply(res.decision())
    assert scanned == [False, True, True]
    assert check_plant(tiny, plant) == []


def test_the_scan_skips_plans_the_dual_bound_proves_no_cheaper(tiny):
    """Members after the winner whose LP the last LP's reduced costs bound above the best so far are not solved,
    and every one skipped is indeed no cheaper (solved here to check)."""
    state = plant_for(tiny, 1).state(H)
    ens = FixedPredictor(tiny, [1, 3, 4, 4, 3, 2], H)
    res = Controller(
        tiny, ens, ControlConfig.offline(own_plans=False, polish_s=5.0, polish_mip_gap=1e-9, polish_descent_share=0.0)
    ).decide(state)
    assert res.status == ControlStatus.OK
    solved = {a.source for a in res.attempts if a.source.startswith("network:")}
    skipped = {f"network:{r}" for r in range(len(ens))} - solved
    assert "network:0" in solved and skipped
    session = LpSession(tiny, state)
    lps = {f"network:{r}": session.solve(c).objective for r, c in enumerate(ens.candidates)}
    best = min(lps[s] for s in solved if lps[s] is not None)
    assert all(lps[s] is None or lps[s] >= best - 1e-6 * abs(best) for s in skipped)


def test_a_fallback_plan_takes_the_scan_and_the_descent_too(tiny, monkeypatch):
    """No member to answer (an empty ensemble): the shifted plan answers, and the demand-built plans and the descent still improve
    it (the answer names the plan it came from); with the polish off it stays the shifted plan."""
    import service.control.controller as c

    state = with_rates(plant_for(tiny, 1).state(H), 3.0)
    monkeypatch.setattr(c, "initial_plan", lambda net, h: keep_order(net, h, 1))  # dear at triple demand
    ens = EmptyEnsemble()
    cfg = dict(polish_mip_gap=1e-9, polish_max_s=0.0)
    plain = Controller(tiny, ens, ControlConfig.offline(**cfg)).decide(state)
    served = Controller(tiny, ens, ControlConfig.offline(polish_s=5.0, **cfg)).decide(state)
    assert plain.status == served.status == ControlStatus.OK
    assert plain.source == SHIFT and served.attempts[0].source == SHIFT
    assert served.source != SHIFT and served.objective < plain.objective * (1 - 1e-6)
    plan = served.source.split("+")[0].removeprefix(FALLBACK)  # the networks gave no plan: the source says so
    assert served.source.startswith(FALLBACK) and plan in {x.name for x in own_plans(tiny, state, None)} | {"shift"}
    assert check_window(tiny, state, served.result) == []


def test_the_members_plans_after_the_winner_are_each_own_plan_then_its_units_in_the_planned_order(tiny):
    """Own plans from rank ``tried`` on, planned-order variants from rank ``reordered`` on; a variant equal to its
    member's own plan, or to a plan already listed, is not listed again (its LP would be solved twice)."""
    planned = keep_order(tiny, H, 2)
    other = Integers(planned.units, tuple(np.zeros_like(o) for o in planned.order))
    names = lambda plans: [c.name for _, c in plans]  # noqa: E731
    assert names(member_plans(tiny, [planned, other], 0, 0)) == ["network:0", "network:1"]
    assert names(member_plans(tiny, [planned, other, other], 1, 0)) == ["network:1", "network:1" + PLANNED_ORDER]
    assert names(member_plans(tiny, [other, keep_order(tiny, H, 3)], 1, 0)) == [
        "network:0" + PLANNED_ORDER,
        "network:1",
    ]
    assert names(member_plans(tiny, [other, other], 2, 1)) == ["network:1" + PLANNED_ORDER]
    assert member_plans(tiny, [other, other], 2, 2) == []
    for _, plan in member_plans(tiny, [other, keep_order(tiny, H, 3)], 0, 0):
        assert check(tiny, plan.integers) == []  # every listed plan keeps the integer rules
