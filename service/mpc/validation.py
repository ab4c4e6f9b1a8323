"""The one validator of an MPC state: every rule it breaks, as data.

A rule is a plain function that returns a list of :class:`Violation`; the validator runs the rules in
three phases so that a rule may assume what the phases before it established:

1. :data:`STATE_RULES` see the whole state (horizon, number of lines, ``s0``);
2. :func:`shapes` checks each line's arrays (shape, numeric, finite);
3. :data:`LINE_RULES` see one line whose arrays have the right shapes (signs, ranges, order of times).

A phase that finds anything stops the phases after it (for a line: that line's value rules), because their
rules would index arrays of the wrong shape. To add a rule (e.g. physical sense), write a function of a
:class:`LineCheck` (or of ``(network, state, tolerances)``) and append it to the tuple; tolerances it needs
go into :class:`Tolerances`. :func:`check_state` raises :class:`StateError` carrying the list; callers (the
API codec) map each violation to a field of their own, without reading the message.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from service.errors import StateError
from service.mpc.state import HISTORY, LineState, MpcState
from service.network.case import Line, Network

MAX_PER_RULE = 5  # entries one rule reports per line: enough to see a pattern, bounded for a bad request

PAIR_FIELDS = ("departure", "arrival", "running", "units", "boarded", "arrived", "transferred", "planned_arrival")
NONNEGATIVE = ("boarded", "arrived", "transferred", "waiting", "rates", "running")


@dataclass(frozen=True)
class Violation:
    """One broken rule: which field of which line, at which array index, and what is wrong.

    ``field`` is the name of a :class:`~service.mpc.state.LineState` field (``line`` set) or of an
    :class:`~service.mpc.state.MpcState` field (``line`` None: ``horizon``, ``lines``, ``s0``). ``index`` is
    the array index (``(p, h)``, ``(p,)`` or empty for the whole field).
    """

    field: str
    line: str | None
    index: tuple[int, ...]
    message: str

    def path(self, line_index: int | None = None) -> str:
        """``lines[0] (T1).units[3][1]``: the field as a client names it (``line_index`` is the client's)."""
        where = "" if self.line is None else f"lines[{line_index}] ({self.line})."
        return where + self.field + "".join(f"[{i}]" for i in self.index)


@dataclass(frozen=True)
class Tolerances:
    """Slack of the rules that compare measured values (units as the fields they compare)."""

    time_s: float = 1e-6  # s: an arrival may be this much after its departure (rounding of measured times)


@dataclass(frozen=True)
class LineCheck:
    """What a line rule sees: the network, the line (its index ``m`` in network order) and its state."""

    network: Network
    m: int
    line: Line
    state: LineState
    horizon: int
    tolerances: Tolerances

    def violation(self, field: str, index: Sequence[int], message: str) -> Violation:
        return Violation(field, self.line.code, tuple(int(i) for i in index), message)


StateRule = Callable[[Network, MpcState, Tolerances], list[Violation]]
LineRule = Callable[[LineCheck], list[Violation]]


# ------------------------------------------------------------------------------------------ state rules


def horizon(network: Network, state: MpcState, tol: Tolerances) -> list[Violation]:
    if not isinstance(state.horizon, (int, np.integer)) or state.horizon < HISTORY + 2:
        return [Violation("horizon", None, (), f"bad value {state.horizon!r} (expected an integer >= {HISTORY + 2})")]
    return []


def line_count(network: Network, state: MpcState, tol: Tolerances) -> list[Violation]:
    if len(state.lines) != len(network.lines):
        return [Violation("lines", None, (), f"{len(state.lines)} given, the network has {len(network.lines)}")]
    return []


def window_start(network: Network, state: MpcState, tol: Tolerances) -> list[Violation]:
    J = network.timetable.services
    if state.s0 > J:
        return [Violation("s0", None, (), f"bad value {state.s0} (the day has {J} services)")]
    return []


STATE_RULES: tuple[StateRule, ...] = (horizon, line_count, window_start)


# ------------------------------------------------------------------------------------------ line rules


def shapes(c: LineCheck) -> list[Violation]:
    """Every array has its shape (platforms x history services, or x services k = 0..N) and finite numbers."""
    P, N = c.line.platforms, c.horizon
    expected = {f: (P, HISTORY) for f in PAIR_FIELDS} | {"waiting": (P,), "rates": (P, N + 1)}
    out = []
    for f, shape in expected.items():
        a = np.asarray(getattr(c.state, f))
        if a.shape != shape:
            out.append(c.violation(f, (), f"shape {a.shape}, expected {shape} (platforms x services)"))
        elif not np.issubdtype(a.dtype, np.number):
            out.append(c.violation(f, (), f"not numbers (dtype {a.dtype})"))
        elif not np.isfinite(a).all():
            for i in np.argwhere(~np.isfinite(a))[:MAX_PER_RULE]:
                out.append(c.violation(f, i, f"not a finite number ({a[tuple(i)].item()!r})"))
    return out


def signs(c: LineCheck) -> list[Violation]:
    out = []
    for f in NONNEGATIVE:
        a = np.asarray(getattr(c.state, f))
        for i in np.argwhere(a < 0)[:MAX_PER_RULE]:
            out.append(c.violation(f, i, f"negative value {a[tuple(i)].item()!r}"))
    return out


def units_range(c: LineCheck) -> list[Violation]:
    """Compositions within the case's range; the last platform (runs into the depot) is not checked."""
    ops = c.network.operations
    u = np.asarray(c.state.units)[: c.line.platforms - 1]
    bad = (u < ops.units_min) | (u > ops.units_max) | (u != np.round(u))
    return [c.violation("units", i, f"bad value {u[tuple(i)].item()!r} (expected an integer in "
                                    f"[{ops.units_min}, {ops.units_max}])")
            for i in np.argwhere(bad)[:MAX_PER_RULE]]


def departures_increase(c: LineCheck) -> list[Violation]:
    d = np.asarray(c.state.departure)
    return [c.violation("departure", [p], f"history departures {d[p].tolist()} are not increasing")
            for p in np.flatnonzero(d[:, 1] <= d[:, 0])[:MAX_PER_RULE]]


def arrival_before_departure(c: LineCheck) -> list[Violation]:
    a, d = np.asarray(c.state.arrival), np.asarray(c.state.departure)
    return [c.violation("arrival", i, f"arrival {a[tuple(i)].item()} is after the departure {d[tuple(i)].item()}")
            for i in np.argwhere(a > d + c.tolerances.time_s)[:MAX_PER_RULE]]


def planned_arrivals_increase(c: LineCheck) -> list[Violation]:
    pa = np.asarray(c.state.planned_arrival)
    return [c.violation("planned_arrival", [p], f"planned arrivals {pa[p].tolist()} are not increasing")
            for p in np.flatnonzero(pa[:, 1] <= pa[:, 0])[:MAX_PER_RULE]]


def depot(c: LineCheck) -> list[Violation]:
    d = c.state.depot
    if isinstance(d, (bool, np.bool_)) or not isinstance(d, (int, np.integer)) or d < 0:
        return [c.violation("depot", (), f"bad value {d!r} (expected an integer >= 0)")]
    return []


LINE_RULES: tuple[LineRule, ...] = (signs, units_range, departures_increase, arrival_before_departure,
                                    planned_arrivals_increase, depot)


# ------------------------------------------------------------------------------------------ the validator


def validate_state(network: Network, state: MpcState, tolerances: Tolerances = Tolerances(),
                   state_rules: Sequence[StateRule] = STATE_RULES,
                   line_rules: Sequence[LineRule] = LINE_RULES) -> list[Violation]:
    """Every violation of ``state`` against ``network`` (empty: the state fits), lines in network order."""
    out = [v for rule in state_rules for v in rule(network, state, tolerances)]
    if out:
        return out
    for m, (ln, ls) in enumerate(zip(network.lines, state.lines)):
        c = LineCheck(network, m, ln, ls, int(state.horizon), tolerances)
        found = shapes(c)
        if not found:
            found = [v for rule in line_rules for v in rule(c)]
        out.extend(found)
    return out


def describe(network: Network, violations: Sequence[Violation]) -> str:
    """One message naming every violation, lines by their index in network order."""
    index = {ln.code: m for m, ln in enumerate(network.lines)}
    return "; ".join(f"{v.path(index.get(v.line or ''))}: {v.message}" for v in violations)


def check_state(network: Network, state: MpcState, tolerances: Tolerances = Tolerances()) -> None:
    """Raise :class:`StateError` carrying every violation of ``state``; the entry points of the core call this."""
    found = validate_state(network, state, tolerances)
    if found:
        raise StateError(describe(network, found), found)
