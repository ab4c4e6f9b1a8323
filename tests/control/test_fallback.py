import numpy as np

from service.control.fallback import initial_plan, shifted_plan
from service.mpc.heuristics import keep_order
from service.mpc.state import Integers
from tests.control.control_support import HORIZON


def test_shift_moves_every_service_up_and_copies_the_last(tiny):
    K = HORIZON - 2
    ln = tiny.lines[0]
    units = np.arange(K) % 4 + 1
    order = np.tile([1, 0], (K, 1))
    order[-1] = [1, 1]
    out = shifted_plan(tiny, Integers((units,), (order,)), HORIZON)
    np.testing.assert_array_equal(out.units[0][:-1], units[1:])
    np.testing.assert_array_equal(out.order[0][:-1], order[1:])
    np.testing.assert_array_equal(out.order[0][-1], order[-1])
    lag = ln.return_lag[0]
    src = K - 1 - lag
    if out.order[0][src, 1]:
        src -= 1
    assert out.units[0][-1] == out.units[0][src]


def test_wrong_shapes_give_the_initial_plan(tiny):
    prev = keep_order(tiny, HORIZON + 4)
    out = shifted_plan(tiny, prev, HORIZON)
    init = initial_plan(tiny, HORIZON)
    np.testing.assert_array_equal(out.units[0], init.units[0])
    assert (init.units[0] == tiny.operations.baseline_units).all()
