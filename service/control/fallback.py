"""Integer plans for the fallback ladder that need no network (docs/model.md (39), (40)).

Pure functions of arrays. Free-service axis ``f = k - 2`` (``K = horizon - 2`` services); order candidates
``c`` earliest run first, so candidate 0 is the run ``return_lag[0]`` services earlier.
"""

from __future__ import annotations

import numpy as np

from service.mpc.heuristics import keep_order
from service.mpc.state import HISTORY, Integers
from service.network.case import Network


def initial_plan(network: Network, horizon: int) -> Integers:
    """The "previous plan" before any step: baseline composition in the planned order (docs/model.md (39))."""
    return keep_order(network, horizon, network.operations.baseline_units)


def shifted_plan(network: Network, previous: Integers, horizon: int) -> Integers:
    """Last step's integers shifted by one service (docs/model.md (40)).

    The new last service copies the order bits of the previous last service, and its composition from the
    service ``lag = return_lag[0]`` earlier (one more if that service's second order bit is set): the run whose
    units it reuses. Shapes that do not fit ``horizon`` fall back to :func:`initial_plan`.
    """
    K = horizon - HISTORY
    units, order = [], []
    for m, ln in enumerate(network.lines):
        u0, o0 = np.asarray(previous.units[m]), np.asarray(previous.order[m])
        if u0.shape != (K,) or o0.shape != (K, len(ln.return_lag)):
            return initial_plan(network, horizon)
        u = np.concatenate([u0[1:], [0]]).astype(int)
        o = np.concatenate([o0[1:], o0[-1:]]).astype(int)
        lag = int(ln.return_lag[0])
        src = K - 1 - lag
        if 0 <= src < K and o.shape[1] > 1 and o[src, 1]:
            src -= 1
        u[-1] = u[src] if 0 <= src < K else network.operations.baseline_units
        units.append(u)
        order.append(o)
    return Integers(tuple(units), tuple(order))
