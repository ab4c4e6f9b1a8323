"""Every error this project raises on purpose, in one tree.

    ReschedError            base: every message names the field and the bad value
    ├── CaseError           a case file (network data) is missing a key or holds a bad value
    ├── StateError          an MPC state or decision does not fit the network; carries the violations as data
    ├── SettingsError       a setting (``RESCHED_*`` environment variable) holds a bad value
    ├── StorageError        the database failed (connection, migration, query); wraps the SQLAlchemy error
    ├── EnsembleError       a models directory is missing, damaged, or made for another case or format
    ├── SolverError         HiGHS refused a model or a call (not an outcome: "infeasible" is a status)
    ├── EpisodeError        a closed-loop episode stopped where a whole one is required (ensemble selection)
    └── ProblemError        (service.api.problems) an answer the API gives as problem+json; the API maps the
                            errors above to it at its edge

Solver outcomes such as "infeasible" or "time limit" and a controller that finds no schedule are not errors:
they are statuses in results (``mpc.results.Status``, ``control.controller.Outcome``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from service.mpc.validation import Violation


class ReschedError(Exception):
    """Base class: every message names the field and the bad value."""


class CaseError(ReschedError, ValueError):
    """The case data is invalid."""


class StateError(ReschedError, ValueError):
    """A state, forecast or integer decision is invalid for the network.

    ``violations`` lists every rule the state breaks (see :mod:`service.mpc.validation`); callers map them
    field by field instead of parsing the message. A misuse found outside the validator (e.g. integers of the
    wrong shape) carries none.
    """

    def __init__(self, message: str, violations: Sequence[Violation] = ()):
        super().__init__(message)
        self.violations: tuple[Violation, ...] = tuple(violations)


class SettingsError(ReschedError, ValueError):
    """A setting (environment variable) holds a bad value."""


class StorageError(ReschedError, RuntimeError):
    """The database is unreachable or a statement failed."""


class EnsembleError(ReschedError):
    """A models directory is missing, damaged, or made for another case or format."""


class SolverError(ReschedError, RuntimeError):
    """HiGHS refused a model, a basis or a call on a model in the wrong mode."""


class EpisodeError(ReschedError, RuntimeError):
    """A closed-loop episode ended without a schedule where only a whole episode can be scored."""
