"""Stage costs (docs/model.md (27), (28)): the nonlinear index used for every evaluation, and its linear surrogate.

Arrays share one shape (any, e.g. ``[P, N]`` of a window or ``[P]`` of one applied service per platform);
``energy`` broadcasts along platforms.
"""

from __future__ import annotations

import numpy as np

from service.network.case import Cost


def nonlinear_cost(w: Cost, departure, scheduled, scheduled_next, waiting, left, units, energy) -> float:
    """sum w1 [n (d - d_pre) + n_after (d_pre_next - d)] + w2 l E."""
    d = np.asarray(departure, float)
    passenger = np.asarray(waiting) * (d - scheduled) + np.asarray(left) * (scheduled_next - d)
    return float(w.w1 * passenger.sum() + w.w2 * (np.asarray(units) * energy).sum())


def linear_cost(w: Cost, interval: float, waiting, left, units, energy) -> float:
    """sum w1 T (w3 n + n_after) + w2 l E: the MILP's objective on the same quantities."""
    passenger = interval * (w.w3 * np.asarray(waiting) + np.asarray(left))
    return float(w.w1 * passenger.sum() + w.w2 * (np.asarray(units) * energy).sum())
