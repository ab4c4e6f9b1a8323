"""Expected rates integrate the sectional flows; Poisson scenarios are seeded."""

import numpy as np

from service.network.demand import _read_flows, expected_rates, poisson_scenario


def test_expected_rates_integrate_the_flows(beijing):
    exp = expected_rates(beijing)
    for m, ln in enumerate(beijing.lines):
        flows = _read_flows(beijing, m, None)
        dep = beijing.planned_departure(m, np.arange(exp.rates[m].shape[1]))
        length = np.diff(np.concatenate([np.zeros((ln.platforms, 1)), dep], axis=1), axis=1)
        # services cover 04:00 until after the last scheduled departure, inside the 40 demand slots
        covered = (exp.rates[m] * length).sum(axis=1)
        until = dep[:, -1]
        slot = beijing.demand["slot_seconds"]
        full = (until // slot).astype(int)
        expected = np.array([flows[p, : full[p]].sum() + flows[p, full[p]] * (until[p] % slot) / slot
                             for p in range(ln.platforms)])
        assert np.allclose(covered, expected)
        assert (exp.rates[m][~ln.has_demand] == 0).all()


def test_poisson_scenarios_are_seeded(beijing):
    exp = expected_rates(beijing)
    a, b, c = (poisson_scenario(beijing, exp, s) for s in (1, 1, 2))
    assert all(np.array_equal(x, y) for x, y in zip(a.rates, b.rates))
    assert not all(np.array_equal(x, y) for x, y in zip(a.rates, c.rates))
    dep = beijing.planned_departure(0, np.arange(a.rates[0].shape[1]))
    length = np.diff(np.concatenate([np.zeros((24, 1)), dep], axis=1), axis=1)
    counts = a.rates[0] * length
    assert np.allclose(counts, np.round(counts))
