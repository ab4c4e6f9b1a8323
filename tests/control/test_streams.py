"""Warm starts per dispatch stream: separate bases and plans, LRU eviction, restore per stream."""

import pytest

from service.control.config import ControlConfig
from service.control.controller import Controller
from service.control.streams import DEFAULT_STREAM, StreamCache
from service.mpc.heuristics import keep_order
from tests.conftest import plant_for
from tests.control.control_support import HORIZON, FixedPredictor


def test_cache_keeps_fields_and_evicts_the_least_recently_used():
    cache = StreamCache(2)
    plan = (5, keep_order.__name__)
    cache.update("a", 10, basis="basis-a")
    cache.update("b", 10, basis="basis-b", previous=plan)
    cache.update("a", 10, previous=plan)  # the basis stays
    assert cache.get("a", 10).basis == "basis-a" and cache.get("a", 10).previous == plan
    assert cache.get("b", 10).basis == "basis-b"  # b is now the most recent
    cache.update("c", 10, basis="basis-c")  # evicts a, the least recently used
    assert cache.streams() == [("b", 10), ("c", 10)]
    assert cache.get("a", 10).basis is None and len(cache) == 2
    assert cache.latest_basis(10) == "basis-c" and cache.latest_basis(20) is None
    cache.restore("b", 10, (9, "stored"))
    assert cache.get("b", 10).previous == plan  # a plan of this process wins over a stored one
    cache.restore("d", 10, (9, "stored"))
    assert cache.get("d", 10).previous == (9, "stored") and len(cache) == 2
    with pytest.raises(ValueError):
        StreamCache(0)


def test_interleaved_streams_keep_separate_bases_and_plans(tiny):
    ctl = Controller(tiny, FixedPredictor(tiny, [2]), ControlConfig.offline(streams=2))
    a, b = plant_for(tiny, 1).state(HORIZON), plant_for(tiny, 2).state(HORIZON)
    assert a.s0 != b.s0
    ra = ctl.decide(a, stream="a")
    rb = ctl.decide(b, stream="b")
    assert ra.stream == "a" and rb.stream == "b"
    wa, wb = ctl.streams.get("a", HORIZON), ctl.streams.get("b", HORIZON)
    assert wa.basis is not None and wb.basis is not None and wa.basis is not wb.basis
    assert wa.previous[0] == a.s0 and wb.previous[0] == b.s0
    assert ctl.streams.get(DEFAULT_STREAM, HORIZON).previous is None
    # a third stream evicts the least recently used ("a": "b" was used after it)
    ctl.decide(a, stream="c")
    assert ("a", HORIZON) not in ctl.streams.streams() and len(ctl.streams) == 2


def test_the_shifted_plan_comes_from_the_same_stream(tiny, monkeypatch):
    """Fallback (a) of stream "b" shifts b's previous answer, not the one answered last to another stream."""
    import service.control.controller as c

    used = []
    real = c.shifted_plan
    monkeypatch.setattr(c, "shifted_plan", lambda net, ints, h: used.append(ints) or real(net, ints, h))
    ctl = Controller(tiny, FixedPredictor(tiny, [2]))
    pa, pb = plant_for(tiny, 1), plant_for(tiny, 2)
    ra = ctl.decide(pa.state(HORIZON), stream="a")
    rb = ctl.decide(pb.state(HORIZON), stream="b")
    pa.apply(ra.decision())
    pb.apply(rb.decision())
    ctl.decide(pa.state(HORIZON), stream="a")  # a is answered last
    plan_b = ctl.streams.get("b", HORIZON).previous[1]
    ctl.ensemble.candidates = [keep_order(tiny, HORIZON, 4)]  # infeasible: the ladder runs
    ctl.decide(pb.state(HORIZON), stream="b")
    assert used and used[-1] is plan_b
