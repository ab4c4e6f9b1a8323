"""The open-loop ranking: its greedy order (checked by brute force), its states, and that its served gap is what the
controller serves with the polish off."""

import json

import numpy as np
import pytest

from lab.learning import open_loop
from lab.learning.selection import select
from service.control.config import ControlConfig
from service.control.controller import Controller
from service.inference.ensemble import load_ensemble

NAN = np.nan


def cheapest_mean(gaps, fallback, order):
    return open_loop.cheapest(gaps[list(order)], fallback).mean()


def test_the_first_member_is_the_best_alone_and_the_next_covers_its_infeasible_states():
    gaps = np.array(
        [
            [0.01, 0.01, NAN, 0.01],  # best where feasible, but infeasible on state 2
            [0.02, 0.02, 0.02, 0.02],  # feasible everywhere
            [0.05, 0.05, 0.00, 0.05],
        ]
    )  # only good on state 2
    fallback = np.array([0.02, 0.02, 0.02, 0.02])  # cheap enough that net 0 comes first alone
    order = open_loop.greedy_order(gaps, fallback)
    assert order == [0, 2, 1]  # 2 serves state 2 better than 1 does; 1 then changes nothing
    assert cheapest_mean(gaps, fallback, order[:2]) == pytest.approx(0.0075)
    assert open_loop.first_feasible(gaps[[0, 2]], fallback).tolist() == [0.01, 0.01, 0.0, 0.01]
    assert open_loop.first_feasible(gaps[[2, 0]], fallback).tolist() == [0.05, 0.05, 0.0, 0.05]
    assert open_loop.cheapest(gaps[[2, 0]], fallback).tolist() == [0.01, 0.01, 0.0, 0.01]


def test_each_member_is_the_best_next_one_given_those_before_it():
    rng = np.random.default_rng(3)
    for _ in range(20):
        gaps = rng.uniform(0, 0.05, size=(5, 7))
        gaps[rng.uniform(size=gaps.shape) < 0.3] = NAN
        fallback = rng.uniform(0.05, 0.2, size=7)
        order = open_loop.greedy_order(gaps, fallback)
        assert sorted(order) == list(range(5))
        best_one = min(cheapest_mean(gaps, fallback, [i]) for i in range(5))
        assert cheapest_mean(gaps, fallback, order[:1]) == pytest.approx(best_one)
        # each member is the best next one given those before it
        for k in range(1, 5):
            nxt = min(cheapest_mean(gaps, fallback, [*order[:k], i]) for i in range(5) if i not in order[:k])
            assert cheapest_mean(gaps, fallback, order[: k + 1]) == pytest.approx(nxt)


def test_states_lie_in_their_bins_and_varying_demand_changes_the_state(tiny):
    bins = [(12, 26), (26, 40)]
    drawn = open_loop.draw(tiny, 2, (0.6, 1.6), bins)
    assert len(drawn) == 8 and drawn == open_loop.draw(tiny, 2, (0.6, 1.6), bins)  # a pure function
    assert all(lo <= d.s0 < hi for d, (lo, hi) in zip(drawn, [bins[0]] * 4 + [bins[1]] * 4))
    nominal, scaled = drawn[0].state(tiny, 10), drawn[1].state(tiny, 10)
    assert drawn[0].seed == drawn[1].seed and drawn[1].demand == (0.6, 1.6)
    assert not np.allclose(nominal.lines[0].rates, scaled.lines[0].rates)
    assert len(open_loop.draw(tiny, 1, (1.0, 1.0), bins)) == 2  # nominal data: nominal states only
    assert open_loop.default_bins(tiny) == [(12, 19), (19, 26), (26, 33), (33, 40)]


def test_open_loop_selection_scores_what_the_controller_serves(tiny_nets, tiny, tmp_path, monkeypatch):
    ref = tmp_path / "ref.json"
    man = select(
        tiny_nets, tmp_path / "m", size=2, time_limit=30, criterion="open-loop", states=2, progress=False, reference=ref
    )
    sel = man["selection"]
    assert (
        sel["criterion"] == "open-loop" and len(sel["ranked"]) == 2 and len(sel["states"]) == 16
    )  # 4 bins, 2 seeds, 2 demands
    assert [n["name"] for n in man["networks"]] == [r["name"] for r in sel["ranked"]]
    ens = load_ensemble(tmp_path / "m", tiny)
    checked = 0
    for s in sel["states"]:
        assert s["best_known"] <= s["reference"]["objective"] + 1e-9 and s["served_gap"] >= 0
        drawn = open_loop.Drawn(s["seed"], tuple(s["demand"]), s["s0"])
        ctl = Controller(tiny, ens, ControlConfig.offline(polish_s=0.0))
        res = ctl.decide(drawn.state(tiny, 10))
        ctl.close()
        if res.source.startswith("network"):  # the fallback is scored as the keep-order plan
            assert res.objective == pytest.approx(s["best_known"] * (1 + s["served_gap"]), rel=1e-6)
            checked += 1
    assert checked >= 4
    served = [s["served_gap"] for s in sel["states"]]
    assert sel["served"]["mean_gap"] == pytest.approx(np.mean(served))
    assert all(s["cheapest_gap"] <= s["served_gap"] + 1e-12 for s in sel["states"])

    calls = []
    real = open_loop.reference_job
    monkeypatch.setattr(open_loop, "reference_job", lambda job: calls.append(job) or real(job))
    again = select(
        tiny_nets, tmp_path / "n", size=1, time_limit=30, criterion="open-loop", states=2, progress=False, reference=ref
    )
    assert calls == [] and len(json.loads(ref.read_text())) == 16  # the MILPs of the first ranking, reused
    assert [n["name"] for n in again["networks"]] == [sel["ranked"][0]["name"]]


def test_an_unknown_criterion_is_refused(tiny_nets, tmp_path):
    with pytest.raises(ValueError, match="criterion: bad value"):
        select(tiny_nets, tmp_path, criterion="vibes", progress=False)
