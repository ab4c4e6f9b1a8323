"""Errors of the rescheduling core.

    ReschedError            base of every error raised on purpose by this package
    ├── CaseError           a case file (network data) is missing a key or holds a bad value
    └── StateError          an MPC state or decision does not fit the network (shape, sign, NaN, name)

Solver outcomes such as "infeasible" or "time limit" are not errors: they are statuses in results.
"""


class ReschedError(Exception):
    """Base class: every message names the field and the bad value."""


class CaseError(ReschedError, ValueError):
    """The case data is invalid."""


class StateError(ReschedError, ValueError):
    """A state, forecast or integer decision is invalid for the network."""
