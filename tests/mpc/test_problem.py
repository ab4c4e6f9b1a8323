"""The problem as arrays: a well-formed CSC matrix, history fixed by bounds, the integer layout, read-out."""

import dataclasses

import numpy as np
import pytest

from service.errors import StateError
from service.mpc.heuristics import keep_order
from service.mpc.problem import build_problem, compositions, integer_values, schedule
from service.mpc.state import HISTORY, Integers
from tests.conftest import plant_for

N = 8


@pytest.fixture(scope="module")
def state(tiny):
    return plant_for(tiny, 3).state(N)


@pytest.fixture(scope="module")
def problem(tiny, state):
    return build_problem(tiny, state)


def test_csc_is_well_formed(problem):
    rows, cols = problem.shape
    assert len(problem.a_start) == cols + 1 and problem.a_start[0] == 0 and problem.a_start[-1] == problem.nnz
    assert (np.diff(problem.a_start) >= 0).all()
    assert problem.a_index.min() >= 0 and problem.a_index.max() < rows and (problem.a_value != 0).all()
    assert (problem.col_lower <= problem.col_upper).all() and (problem.row_lower <= problem.row_upper).all()


def test_history_is_fixed_to_the_measured_values(tiny, state, problem):
    lay, ls = problem.layout[0], state.lines[0]
    d = lay.blocks["d"][:, :HISTORY]
    assert np.array_equal(problem.col_lower[d], problem.col_upper[d])
    assert np.allclose(problem.col_lower[d] + problem.t_ref, ls.departure)
    n0 = lay.blocks["n"][:, 0]
    assert np.allclose(problem.col_lower[n0], ls.waiting) and np.allclose(problem.col_upper[n0], ls.waiting)
    free = lay.blocks["d"][:, HISTORY:]
    assert (problem.col_lower[free] < problem.col_upper[free]).all()


def test_integer_layout(tiny, problem):
    C = len(tiny.lines[0].return_lag)
    K = N - HISTORY
    assert len(problem.integer) == K * (1 + C)
    assert set(problem.integer) == set(problem.layout[0].units) | set(problem.layout[0].order.ravel())


def test_compositions_come_from_the_origin_decision_or_the_history(tiny, state):
    ln = tiny.lines[0]
    col, const = compositions(ln, np.asarray(state.lines[0].units), N)
    assert (col[0, HISTORY:] == np.arange(N - HISTORY)).all()  # platform 0: the decisions themselves
    known = col < 0
    assert known[:, :HISTORY].all() and (const[known][: ln.platforms] >= 0).all()


def test_integer_values_and_schedule_read_out(tiny, state, problem):
    ints = keep_order(tiny, N, 2)
    idx, val = integer_values(problem, ints)
    assert len(idx) == len(problem.integer) and set(val[: N - HISTORY]) == {2.0}
    x = np.clip(np.zeros(len(problem.cost)), problem.col_lower, problem.col_upper)
    x[idx] = val
    lines, found = schedule(problem, x)
    assert found.units[0].tolist() == ints.units[0].tolist()
    assert np.allclose(lines[0].departure[:, :HISTORY], state.lines[0].departure)  # back on the case's clock


def test_integers_of_the_wrong_shape_are_a_state_error(tiny, problem):
    ints = keep_order(tiny, N, 2)
    with pytest.raises(StateError, match="shapes"):
        integer_values(problem, Integers(units=(ints.units[0][:-1],), order=ints.order))


def test_a_larger_depot_only_loosens_rows(tiny, state, problem):
    rich = build_problem(tiny, dataclasses.replace(state, lines=(dataclasses.replace(state.lines[0], depot=99),)))
    assert rich.shape == problem.shape and (rich.row_upper >= problem.row_upper).all()
