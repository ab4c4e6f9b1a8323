"""The controller's state and decisions: frozen dataclasses of numpy arrays with named axes.

Window indices: at platform ``p`` local service ``k`` is global service ``s_p + k`` with
``s_p = s0 - window_shift[p]`` (see :meth:`Network.window_start`). Local ``k = 0, 1`` are fixed history
(already applied); ``k = 2 .. N-1`` are free. Times are seconds from the case's time origin.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

HISTORY = 2


@dataclass(frozen=True)
class LineState:
    """One line at a window start. Axes ``[p, h]`` with ``h`` = local history service 0, 1."""

    departure: np.ndarray  # [P, 2] s, realised departures of the history services
    arrival: np.ndarray  # [P, 2] s
    running: np.ndarray  # [P, 2] s, running time to p+1 (0 at P-1)
    units: np.ndarray  # [P, 2] int, composition of the history services (the run's units)
    boarded: np.ndarray  # [P, 2] pax, n_depart of the history services
    arrived: np.ndarray  # [P, 2] pax, n_arrive (on board from p-1)
    transferred: np.ndarray  # [P, 2] pax, n_trans
    waiting: np.ndarray  # [P] pax, n_p(0): waiting at the scheduled departure of local service 0
    planned_arrival: np.ndarray  # [P, 2] s, planned arrivals of local services N, N+1 (terminal coupling)
    depot: int  # units available to the window: in the depot or due back from window runs at P-1
    rates: np.ndarray  # [P, N+1] pax/s, forecast rho_p(k) for k = 0..N


@dataclass(frozen=True)
class MpcState:
    """The whole network at one control step: common window start ``s0`` and one :class:`LineState` per line."""

    s0: int
    horizon: int
    lines: tuple[LineState, ...]


@dataclass(frozen=True)
class Integers:
    """The discrete decisions of the free services ``k = 2..N-1`` (axis ``f = k - 2``), one entry per line.

    ``units[line][f]`` is the origin composition in ``units_min..units_max``; ``order[line][f, c]`` is the
    train-order binary of return candidate ``c`` (earliest run first), a non-increasing 0/1 row.
    """

    units: tuple[np.ndarray, ...]
    order: tuple[np.ndarray, ...]


def fifo(lags: tuple[int, ...], order: np.ndarray) -> np.ndarray:
    """The smallest order rows ``[F, C]`` above ``order`` that keep each row non-increasing and each returning
    run returned for the next service too (a run back before service f is back before f + 1); rows that
    already follow the rule are unchanged. ``lags`` is the line's ``return_lag``."""
    o = order.copy()
    lag_list = list(lags)
    pairs = [(c, lag_list.index(lag - 1)) for c, lag in enumerate(lag_list) if lag - 1 in lag_list]
    for f in range(1, len(o)):
        for c, c2 in pairs:
            o[f, c] = max(o[f, c], o[f - 1, c2])
        o[f] = np.maximum.accumulate(o[f][::-1])[::-1]
    return o


@dataclass(frozen=True)
class Decision:
    """What the plant applies at one step: local service 2 on every platform of every line."""

    departure: tuple[np.ndarray, ...]  # [P] s
    arrival: tuple[np.ndarray, ...]  # [P] s (platform 0 only is used: the others follow from upstream)
    running: tuple[np.ndarray, ...]  # [P] s
    units: tuple[int, ...]  # composition of the new service leaving platform 0
