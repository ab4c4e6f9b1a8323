"""The anytime answer: the polish never makes an answer worse or late, and the bound is proven."""

import itertools
import threading
import time

import numpy as np
import pytest

from service.control.anytime import RESERVE_S
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.outcome import PLANNED_ORDER, POLISH, RELAXATION, ControlStatus
from service.control.polish import BoundSource, PolishOutcome, Quality
from service.mpc.heuristics import keep_order
from service.mpc.highs import HighsModel
from service.mpc.results import MpcResult, SolveStatus
from service.mpc.solve import LpSession, solve_lp
from service.mpc.state import Integers
from tests.conftest import plant_for
from tests.control.control_support import HORIZON, FixedPredictor

# own_plans=False throughout: these tests follow the polish from a given network plan, and on the tiny case a
# demand-built plan (tests/control/test_candidates.py) is often the optimum itself, certified before any polish.
PATTERNS = [(0, 0), (1, 0), (1, 1)]
SHORT = 5  # three free services on the tiny case: 12^3 integer assignments to enumerate


def brute_force_optimum(network, state) -> float:
    session = LpSession(network, state)
    best = np.inf
    for combo in itertools.product(range(12), repeat=3):
        units = np.array([1 + c % 4 for c in combo])
        order = np.array([PATTERNS[c // 4] for c in combo])
        res = session.solve(Integers((units,), (order,)))
        if res.status.feasible:
            best = min(best, res.objective)
    return best


@pytest.mark.parametrize("seed", [1, 2])
def test_polished_objective_and_bound_bracket_the_brute_force_optimum(tiny, seed):
    state = plant_for(tiny, seed).state(SHORT)
    optimum = brute_force_optimum(tiny, state)
    ens = FixedPredictor(tiny, [3], SHORT)  # dear on purpose: three units on every service
    learned = solve_lp(tiny, state, ens.candidates[0])
    assert learned.status.feasible and learned.objective > optimum * (1 + 1e-6)
    tol = 1e-6 * abs(optimum)
    # polish with a gap small enough that the relaxation cannot certify the plan away
    res = Controller(
        tiny, ens, ControlConfig.offline(own_plans=False, polish_descent_share=0.0, polish_s=5.0, polish_mip_gap=1e-9)
    ).decide(state)
    assert res.status == ControlStatus.OK and res.polish.outcome == PolishOutcome.IMPROVED
    assert res.source == "network:0+polish" and res.rank == 0
    assert res.objective <= learned.objective and res.polish.improvement > 0
    assert res.polish.improvement == pytest.approx(learned.objective - res.objective, rel=1e-9)
    q = res.quality
    assert q.objective == res.objective and q.bound <= optimum + tol and optimum <= q.objective + tol
    assert 0.0 <= q.certified_gap_pct < 1e-3
    # polish off, certify on: the learned plan, bounded by the LP relaxation
    off = Controller(tiny, ens, ControlConfig.offline(own_plans=False, certify=True)).decide(state)
    assert off.source == "network:0" and off.objective == pytest.approx(learned.objective, rel=1e-9)
    assert off.quality.bound_source == BoundSource.LP_RELAXATION and off.polish.outcome == PolishOutcome.SKIPPED
    assert off.quality.bound <= optimum + tol
    assert off.quality.certified_gap_pct == pytest.approx(
        (learned.objective - off.quality.bound) / learned.objective * 100, rel=1e-9
    )


@pytest.mark.parametrize("seed", [1, 2])
def test_the_descent_then_the_milp_bracket_the_brute_force_optimum(tiny, seed):
    """With the default shares the dear plan first descends (one change at a time), then the MILP polishes what
    is left: never above the learned plan, the bound below the optimum, and the two improvements add up."""
    state = plant_for(tiny, seed).state(SHORT)
    optimum = brute_force_optimum(tiny, state)
    ens = FixedPredictor(tiny, [3], SHORT)
    learned = solve_lp(tiny, state, ens.candidates[0])
    res = Controller(tiny, ens, ControlConfig.offline(own_plans=False, polish_s=5.0, polish_mip_gap=1e-9)).decide(state)
    assert res.status == ControlStatus.OK and res.source.startswith("network:0+descent") and res.rank == 0
    p, tol = res.polish, 1e-6 * abs(optimum)
    assert p.descent_moves > 0 and p.descent_improvement > 0
    assert p.descent_improvement + p.improvement == pytest.approx(learned.objective - res.objective, rel=1e-9)
    assert res.quality.bound <= optimum + tol <= res.objective + 2 * tol <= learned.objective + 2 * tol
    assert any(a.source == "descent" for a in res.attempts)


@pytest.fixture
def milp_limits(monkeypatch):
    """The time limit of every MILP solve, in call order (the solve itself still runs)."""
    seen: list[float] = []
    original = HighsModel.solve_milp

    def spy(self, time_limit=240.0, mip_rel_gap=1e-3, start=None, start_point=None):
        seen.append(time_limit)
        return original(self, time_limit, mip_rel_gap, start, start_point=start_point)

    monkeypatch.setattr(HighsModel, "solve_milp", spy)
    return seen


def test_a_budget_smaller_than_the_polish_cap_bounds_the_solver_time_limit(tiny, plant_state, milp_limits):
    """The clock stands still, so the time left is exactly the budget: the MILP must be given less than it."""
    seen = milp_limits
    ctl = Controller(
        tiny,
        FixedPredictor(tiny, [3]),
        ControlConfig.offline(
            own_plans=False, polish_descent_share=0.0, budget_s=0.5, polish_s=5.0, polish_mip_gap=1e-9
        ),
        clock=lambda: 100.0,
    )
    res = ctl.decide(plant_state)
    assert res.status == ControlStatus.OK and seen == [pytest.approx(0.5 - RESERVE_S)]
    assert ctl.decide(plant_state, budget_s=0.2) and seen[-1] == pytest.approx(0.2 - RESERVE_S)
    # a cap below the budget is the limit
    ctl = Controller(
        tiny,
        FixedPredictor(tiny, [3]),
        ControlConfig.offline(
            own_plans=False, polish_descent_share=0.0, budget_s=10.0, polish_s=1.5, polish_mip_gap=1e-9
        ),
        clock=lambda: 100.0,
    )
    ctl.decide(plant_state)
    assert seen[-1] == pytest.approx(1.5 - RESERVE_S)
    # nothing left: no MILP at all, the learned plan is answered
    n = len(seen)
    res = ctl.decide(plant_state, budget_s=RESERVE_S)
    assert len(seen) == n and res.source == "network:0" and res.polish.outcome == PolishOutcome.SKIPPED


def test_the_polish_cap_counts_from_the_request_not_from_the_learned_plan(tiny, plant_state, milp_limits):
    """The call starts at t = 100 and every later reading is t = 101: the learned plan "took" 1 s, so a 1.5 s cap
    leaves the MILP 0.5 s (less the reserve), and the answer still ends within the cap plus the guard."""
    seen = milp_limits
    readings = iter([100.0])
    ctl = Controller(
        tiny,
        FixedPredictor(tiny, [3]),
        ControlConfig.offline(
            own_plans=False, polish_descent_share=0.0, budget_s=10.0, polish_s=1.5, polish_mip_gap=1e-9
        ),
        clock=lambda: next(readings, 101.0),
    )
    res = ctl.decide(plant_state)
    assert res.status == ControlStatus.OK and seen == [pytest.approx(0.5 - RESERVE_S)]


def test_a_polish_that_raises_keeps_the_learned_answer(tiny, plant_state, monkeypatch):
    def boom(self, *args, **kwargs):
        raise RuntimeError("HiGHS exploded")

    monkeypatch.setattr(HighsModel, "solve_milp", boom)
    ens = FixedPredictor(tiny, [3])
    res = Controller(
        tiny, ens, ControlConfig.offline(own_plans=False, polish_descent_share=0.0, polish_s=5.0, polish_mip_gap=1e-9)
    ).decide(plant_state)
    learned = solve_lp(tiny, plant_state, ens.candidates[0])
    assert res.status == ControlStatus.OK and res.source == "network:0"
    assert res.objective == pytest.approx(learned.objective, rel=1e-9)
    assert res.polish.outcome == PolishOutcome.FAILED and "exploded" in res.polish.reason
    assert res.quality.bound_source == BoundSource.LP_RELAXATION  # the certificate does not need the polish
    assert [a.source for a in res.attempts][-1] == POLISH


def test_a_polish_past_its_limit_is_cancelled_by_the_guard(tiny, plant_state, monkeypatch):
    """A solve that ignores its time limit is cancelled by the guard; what it hands back (here nothing) is used."""
    cancelled = threading.Event()

    def stuck(self, time_limit=240.0, mip_rel_gap=1e-3, start=None, start_point=None):
        assert cancelled.wait(30), "the guard never cancelled the polish"
        return MpcResult(SolveStatus.TIME_LIMIT_NO_SOLUTION, None, None, None, 0.0, 0)

    monkeypatch.setattr(HighsModel, "solve_milp", stuck)
    monkeypatch.setattr(HighsModel, "cancel", lambda self: cancelled.set())
    ens = FixedPredictor(tiny, [3])
    ctl = Controller(
        tiny,
        ens,
        ControlConfig.offline(
            own_plans=False,
            polish_descent_share=0.0,
            budget_s=0.3,
            polish_s=5.0,
            polish_mip_gap=1e-9,
            polish_guard_s=0.05,
        ),
    )
    res = ctl.decide(plant_state)
    assert cancelled.is_set() and res.source == "network:0" and res.polish.outcome == PolishOutcome.FAILED
    assert res.polish.status == "time_limit_no_solution"  # it answered within the grace after the cancel
    for _ in range(500):  # the cancelled solve winds down in its thread, then leaves the running set
        if not ctl.anytime.polishing:
            break
        time.sleep(0.01)
    assert ctl.anytime.polishing == set()


def test_an_answer_does_not_wait_for_a_solve_that_ignores_the_cancel(tiny, plant_state, monkeypatch):
    """HiGHS may not reach a checkpoint for a while: the controller answers with the plan and leaves the solve."""
    release = threading.Event()

    def deaf(self, time_limit=240.0, mip_rel_gap=1e-3, start=None, start_point=None):
        release.wait(30)  # ignores cancel() until the test lets it go
        return MpcResult(SolveStatus.TIME_LIMIT_NO_SOLUTION, None, None, None, 0.0, 0)

    monkeypatch.setattr(HighsModel, "solve_milp", deaf)
    ens = FixedPredictor(tiny, [3])
    ctl = Controller(
        tiny,
        ens,
        ControlConfig.offline(
            own_plans=False,
            polish_descent_share=0.0,
            budget_s=0.3,
            polish_s=5.0,
            polish_mip_gap=1e-9,
            polish_guard_s=0.05,
        ),
    )
    try:
        res = ctl.decide(plant_state)
        assert not release.is_set() and res.source == "network:0" and res.polish.status == "cancelled"
        assert "limit" in res.polish.reason
        assert len(ctl.anytime.polishing) == 1  # still running in the background, reachable by cancel()
    finally:
        release.set()


def test_the_milp_fallback_is_bounded_by_its_own_dual_bound(tiny, plant_state, monkeypatch):
    import service.control.controller as c
    from service.control.predictor import EmptyEnsemble

    bad = keep_order(tiny, 10, 4)
    monkeypatch.setattr(c, "initial_plan", lambda net, h: bad)
    monkeypatch.setattr(c, "keep_order", lambda net, h: bad)
    res = Controller(
        tiny,
        EmptyEnsemble(),
        ControlConfig.offline(own_plans=False, polish_descent_share=0.0, certify=True, polish_s=5.0),
    ).decide(plant_state)
    assert res.source == c.MILP and res.quality.bound_source == BoundSource.MILP
    assert res.quality.bound <= res.objective and res.polish.outcome == PolishOutcome.SKIPPED


def test_quality_gap_and_tightening():
    q = Quality(200.0, None, None)
    assert q.certified_gap_pct is None
    q = q.tightened(190.0, BoundSource.LP_RELAXATION)
    assert q.certified_gap_pct == pytest.approx(5.0)
    assert q.tightened(180.0, BoundSource.MILP) is q  # a weaker bound changes nothing
    assert q.tightened(199.0, BoundSource.MILP).bound_source == BoundSource.MILP
    assert q.tightened(200.0 + 1e-9, BoundSource.MILP).certified_gap_pct == 0.0  # a bound a tolerance above


def test_without_certificate_or_polish_the_answer_has_no_bound(tiny, plant_state):
    res = Controller(
        tiny, FixedPredictor(tiny, [2]), ControlConfig.offline(own_plans=False, certify=False, polish_s=0.0)
    ).decide(plant_state)
    assert res.status == ControlStatus.OK and res.quality.bound is None and res.quality.certified_gap_pct is None
    assert [a.source for a in res.attempts] == ["network:0"]  # no relaxation solve: today's latency


def test_an_abandoned_solve_still_answers_its_best_schedule(tiny, plant_state, monkeypatch):
    """The improving-solution callback keeps HiGHS' incumbent: a solve given up by the guard still improves."""
    from service.mpc.solve import solve_milp

    best = solve_milp(tiny, plant_state, mip_rel_gap=0.0)
    release = threading.Event()

    def deaf_after_finding(self, time_limit=240.0, mip_rel_gap=1e-3, start=None, start_point=None):
        self.incumbent = (best.objective, best.primal, best.dual_bound)  # as the callback would have kept it
        release.wait(30)
        return MpcResult(SolveStatus.TIME_LIMIT_NO_SOLUTION, None, None, None, 0.0, 0)

    monkeypatch.setattr(HighsModel, "solve_milp", deaf_after_finding)
    ens = FixedPredictor(tiny, [3])
    learned = solve_lp(tiny, plant_state, ens.candidates[0])
    assert best.objective < learned.objective
    ctl = Controller(
        tiny,
        ens,
        ControlConfig.offline(
            own_plans=False,
            polish_descent_share=0.0,
            budget_s=0.3,
            polish_s=5.0,
            polish_mip_gap=1e-9,
            polish_guard_s=0.05,
        ),
    )
    try:
        res = ctl.decide(plant_state)
    finally:
        release.set()
    assert res.source == "network:0+polish" and res.polish.status == "cancelled" and "best" in res.polish.reason
    assert res.objective == pytest.approx(best.objective, rel=1e-9) and res.result.lines is not None
    assert res.quality.bound <= res.objective


def test_the_warm_up_is_not_polished(tiny, plant_state):
    ctl = Controller(
        tiny,
        FixedPredictor(tiny, [3]),
        ControlConfig.offline(own_plans=False, polish_descent_share=0.0, polish_s=5.0, polish_mip_gap=1e-9),
    )
    res = ctl.decide(plant_state, record=False)
    assert res.source == "network:0" and res.polish.reason == "warm-up" and res.quality.bound is not None


def test_the_polish_starts_from_the_cheapest_member_within_its_scan_share(tiny, plant_state, monkeypatch):
    """Member 0's plan is dearer than member 2's (member 1's is infeasible): with a scan share the polish starts
    from (and, if it finds nothing better, answers) member 2's; without one, from member 0's."""
    from service.control import anytime as ctl_module
    from service.control.polish import Polish

    starts = []

    def no_better(problem, plan, *args, **kwargs):
        starts.append(plan.objective)
        return None, Polish(PolishOutcome.UNCHANGED, 0.0)

    monkeypatch.setattr(ctl_module, "polish", no_better)
    units = [3, 4, 2]  # 2 units is not the optimum (1 is), so the relaxation cannot certify it and the polish runs
    costs = [solve_lp(tiny, plant_state, keep_order(tiny, 10, u)).objective for u in units]
    assert costs[1] is None and costs[2] < costs[0]
    cfg = ControlConfig.offline(own_plans=False, polish_descent_share=0.0, polish_s=5.0, polish_mip_gap=1e-9)
    res = Controller(tiny, FixedPredictor(tiny, units), cfg).decide(plant_state)
    assert res.source == "network:2" and res.objective == pytest.approx(costs[2], rel=1e-9)
    assert starts == [pytest.approx(costs[2], rel=1e-9)]
    assert res.quality.objective == res.objective and res.quality.bound <= res.objective
    assert [a.source for a in res.attempts] == ["network:0", RELAXATION, "network:1", "network:2", POLISH]
    assert res.networks_tried == 3  # the scanned members count
    starts.clear()
    off = Controller(
        tiny,
        FixedPredictor(tiny, units),
        ControlConfig.offline(
            own_plans=False, polish_descent_share=0.0, polish_s=5.0, polish_mip_gap=1e-9, polish_scan_share=0.0
        ),
    ).decide(plant_state)
    assert off.source == "network:0" and starts == [pytest.approx(costs[0], rel=1e-9)]


def test_with_the_polish_off_an_uncertified_plan_gives_way_to_the_cheapest_members_plan(tiny, plant_state):
    """The networks alone (polish off, certificate on): a first feasible plan certified above the target gap gives
    way to the cheapest of the members' plans, a member's units in the planned order among them; nothing but the
    members' plans is checked. Certified within the target, or without a certificate (the lab's controller, as in
    the paper), the first feasible member answers."""
    one = keep_order(tiny, HORIZON, 1)
    wrong_order = Integers(one.units, tuple(np.zeros_like(o) for o in one.order))
    costs = {u: solve_lp(tiny, plant_state, keep_order(tiny, HORIZON, u)).objective for u in (1, 2, 3)}
    assert costs[1] < costs[2] < costs[3] and solve_lp(tiny, plant_state, wrong_order).objective != costs[1]
    predictor = FixedPredictor(tiny, [])
    predictor.candidates = [keep_order(tiny, HORIZON, 3), wrong_order, keep_order(tiny, HORIZON, 2)]
    alone = ControlConfig.offline(certify=True, polish_target_gap=1e-9)
    res = Controller(tiny, predictor, alone).decide(plant_state)
    assert res.source == "network:1" + PLANNED_ORDER and res.objective == pytest.approx(costs[1], rel=1e-7)
    # member 2's LP is not solved: member 1's reduced costs already prove its plan no cheaper
    assert res.quality.bound <= res.objective and res.networks_tried == 2
    assert all(a.source.startswith("network:") for a in res.attempts if a.source != RELAXATION)
    assert res.polish.outcome == PolishOutcome.SKIPPED
    for cfg in (ControlConfig.offline(), ControlConfig.offline(certify=True, polish_target_gap=0.99)):
        first = Controller(tiny, predictor, cfg).decide(plant_state)
        assert first.source == "network:0" and first.objective == pytest.approx(costs[3], rel=1e-7)
        assert first.networks_tried == 1


# ------------------------------------------------------------------------------ the budget set by need


def test_the_extension_never_stops_before_the_cap_and_stops_at_the_target_past_it():
    """The stopping rule as HiGHS' interrupt callback applies it, one check per round on a counted clock."""
    from service.control.polish import Extension

    ext = Extension(cap_s=5.0, target_pct=1.0, bound=95.0)
    rounds = [(t, 100.0, -np.inf) for t in range(5)]  # before the cap: never, whatever the gap
    assert not any(ext.stop(*r) for r in rounds) and ext.checks == 0
    assert ext.reason(4.0, 8.0, closed=True) is None  # it ended before the cap: nothing to explain
    assert not ext.stop(5.0, 100.0, 90.0)  # at the cap: 5 % (the LP bound 95 is better than HiGHS' 90)
    assert not ext.stop(6.0, 99.0, 97.0)  # 2.02 %: goes on
    assert ext.stop(7.0, 98.5, 97.6)  # 0.91 %: the target is proven, stop
    assert ext.checks == 3 and ext.gap_at_cap_pct == pytest.approx(5.0)
    why = ext.reason(7.0, 8.0, closed=False)
    assert "5 % at the 5 s polish cap" in why and "above the 1 % target" in why and "stopped once 0.914 %" in why


def test_the_extension_is_not_reported_when_the_target_is_proven_at_the_cap():
    from service.control.polish import Extension

    ext = Extension(cap_s=5.0, target_pct=1.0, bound=None)
    assert ext.stop(5.2, 100.0, 99.5) and ext.reason(5.2, 8.0, closed=False) is None
    assert ext.gap_pct(float("inf"), 99.0) is None and ext.gap_pct(100.0, -np.inf) is None


def test_the_extension_runs_to_its_limit_when_the_target_is_never_proven():
    from service.control.polish import Extension

    ext = Extension(cap_s=5.0, target_pct=1.0, bound=80.0)
    assert not any(ext.stop(5.0 + 0.5 * i, 100.0, 85.0 + i) for i in range(6))  # 15 % .. 10 %
    why = ext.reason(8.0, 8.0, closed=False)
    assert "went on to 8 s, its limit (8 s), with 10 % proven" in why
    assert "until the MILP proved its own gap" in Extension(5.0, 1.0, 80.0, checks=2).reason(6.0, 8.0, closed=True)


def test_highs_stops_where_the_rule_says(beijing, beijing_state):
    """The rule is wired into the MILP's interrupt callback: a rule that says stop at once ends the solve early."""
    problem = LpSession(beijing, beijing_state).problem
    model = HighsModel(problem)
    calls = []
    model.stop_when(lambda primal, dual: calls.append((primal, dual)) or True)
    res = model.solve_milp(60.0, 1e-9, start=keep_order(beijing, 40, 2))
    assert calls and res.status in (SolveStatus.TIME_LIMIT, SolveStatus.TIME_LIMIT_NO_SOLUTION)
    assert all(d <= p for p, d in calls if np.isfinite(p) and np.isfinite(d))


@pytest.mark.parametrize("max_s, extended", [(0.0, False), (1.0, False), (3.0, True)])
def test_the_polish_gets_the_longer_limit_only_with_room_past_the_cap(
    tiny, plant_state, milp_limits, monkeypatch, max_s, extended
):
    """The clock stands still: the MILP's limit is the cap, or POLISH_MAX_S with an extension whose cap is the
    cap (a POLISH_MAX_S at or below POLISH_S never extends), all within the budget."""
    from service.control import anytime as ctl_module

    seen_ext = []
    original = ctl_module.polish

    def spy(*args, **kwargs):
        seen_ext.append(args[-1] if len(args) > 9 else kwargs.get("extension"))
        return original(*args, **kwargs)

    monkeypatch.setattr(ctl_module, "polish", spy)
    cfg = ControlConfig.offline(
        own_plans=False,
        polish_descent_share=0.0,
        budget_s=10.0,
        polish_s=1.5,
        polish_mip_gap=1e-9,
        polish_max_s=max_s,
        polish_target_gap=0.01,
    )
    res = Controller(tiny, FixedPredictor(tiny, [3]), cfg, clock=lambda: 100.0).decide(plant_state)
    assert res.status == ControlStatus.OK
    ext = seen_ext[-1]
    if extended:
        assert milp_limits[-1] == pytest.approx(3.0 - RESERVE_S) and ext.cap_s == pytest.approx(1.5 - RESERVE_S)
        assert ext.target_pct == pytest.approx(1.0) and ext.bound is not None  # the LP relaxation's
    else:
        assert milp_limits[-1] == pytest.approx(1.5 - RESERVE_S) and ext is None
    assert res.polish.extended is None  # the tiny MILP closes at once: no check ever ran past the cap
    budget = Controller(tiny, FixedPredictor(tiny, [3]), cfg, clock=lambda: 100.0).decide(plant_state, budget_s=2.0)
    assert budget.status == ControlStatus.OK and milp_limits[-1] <= 2.0 - RESERVE_S + 1e-9


def test_a_plan_above_the_target_gets_the_scan_and_descent_past_the_cap(tiny):
    """A clock that ticks 0.05 s per reading (counted, not timed): the learned plan and its certificate use up the
    0.5 s cap, so without room past it nothing is scanned; with POLISH_MAX_S the own plans are checked, and the
    answer says why it took longer."""
    import dataclasses

    base = plant_for(tiny, 1).state(SHORT)
    state = dataclasses.replace(
        base, lines=tuple(dataclasses.replace(ls, rates=np.asarray(ls.rates) * 3.0) for ls in base.lines)
    )

    def answer(max_s):
        ticks = itertools.count()
        cfg = ControlConfig.offline(
            polish_s=0.5,
            polish_max_s=max_s,
            polish_target_gap=1e-6,
            polish_mip_gap=1e-9,
            polish_descent_share=0.0,
            certify=True,
        )
        return Controller(tiny, FixedPredictor(tiny, [1], SHORT), cfg, clock=lambda: 100.0 + 0.05 * next(ticks)).decide(
            state
        )

    short, extended = answer(0.0), answer(10.0)
    own = lambda res: [a for a in res.attempts if a.source.startswith(("demand:", "uniform:"))]  # noqa: E731
    assert short.status == extended.status == ControlStatus.OK
    assert not own(short) and short.polish.extended is None and short.polish.extension_end is None
    assert own(extended) and extended.polish.extended is not None and extended.polish.extension_end is not None
    assert "above the 0.0001 % target" in extended.polish.extended
