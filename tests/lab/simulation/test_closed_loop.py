"""The served controller drives the plant in closed loop; every applied service passes the checker."""

from lab.checker import check_plant
from lab.simulation.closed_loop import closed_loop_controller
from lab.simulation.episode import EpisodeSpec, episode
from service.control.predictor import EmptyEnsemble


def test_closed_loop_with_the_fallback_ladder(tiny):
    ep = episode(tiny, closed_loop_controller(tiny, EmptyEnsemble()), EpisodeSpec.draw(tiny, 3), steps=4, horizon=8)
    assert len(ep.steps) == 4
    assert {s.outcome.source for s in ep.steps} <= {"fallback:shift", "fallback:keep_order", "fallback:milp"}
    assert check_plant(tiny, ep.plant) == []


def test_no_schedule_is_an_outcome_with_status_and_reason(tiny, infeasible_state):
    from lab.simulation.closed_loop import closed_loop_controller
    from service.control.outcome import ControlStatus

    out = closed_loop_controller(tiny, EmptyEnsemble())(infeasible_state)
    assert out.decision is None and out.result is None and out.source is None
    assert out.status == ControlStatus.INFEASIBLE and "no schedule" in out.reason and out.time > 0
