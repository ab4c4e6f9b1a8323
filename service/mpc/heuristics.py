"""Integer plans that need no optimisation: the planned train order with a fixed composition (docs/model.md (39))."""

from __future__ import annotations

import numpy as np

from service.mpc.state import HISTORY, Integers
from service.network.case import Network


def planned_order(network: Network, line: int) -> np.ndarray:
    """Return pattern of the planned timetable per candidate: run ``j - lag`` back before run ``j`` leaves."""
    ln, tt, ops = network.lines[line], network.timetable, network.operations
    lags = np.asarray(ln.return_lag)
    return (ln.offset[-1] + ops.t_roll <= lags * tt.interval).astype(int)


def keep_order(network: Network, horizon: int, units: int | None = None) -> Integers:
    """Every free service with ``units`` units (default: the minimum) in the planned train order."""
    u = network.operations.units_min if units is None else units
    K = horizon - HISTORY
    return Integers(
        units=tuple(np.full(K, u, dtype=int) for _ in network.lines),
        order=tuple(np.tile(planned_order(network, m), (K, 1)) for m in range(len(network.lines))),
    )
