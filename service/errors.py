"""Every error this project raises on purpose, in one tree.

    ReschedError            base: every message names the field and the bad value
    ├── ArgumentError       a function or command was given a value outside its domain (a misuse, not data)
    ├── CaseError           a case file (network data) is missing a key or holds a bad value
    ├── StateError          an MPC state or decision does not fit the network; carries its ``Violation``s as data
    ├── SettingsError       a setting (``RESCHED_*`` environment variable) holds a bad value
    ├── DataError           files on disk (dataset shards, training runs, caches) do not fit what reads them
    ├── StorageError        the database failed (connection, migration, query); wraps the SQLAlchemy error
    ├── EnsembleError       a models directory is missing, damaged, or made for another case or format
    ├── SolverError         HiGHS refused a model or a call (not an outcome: "infeasible" is a status)
    ├── EpisodeError        a closed-loop episode stopped where a whole one is required (ensemble selection)
    ├── UsageError          a call that cannot work here: an optional package missing, a result without a decision
    ├── ReloadBusy          a model reload was asked for while one runs
    ├── Refused             admission control has no solver slot (queue full, or the wait passed its deadline)
    ├── BodyTooLarge        a request body passed the size limit while it streamed in
    └── ProblemError        (service.api.problems) an answer the API gives as problem+json; the API maps the
                            errors above to it at its edge

Solver outcomes such as "infeasible" or "time limit" and a controller that finds no schedule are not errors:
they are statuses in results (``service.mpc.results.SolveStatus``, ``service.control.outcome.ControlStatus``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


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


class ReschedError(Exception):
    """Base class: every message names the field and the bad value."""


class ArgumentError(ReschedError, ValueError):
    """A value outside the domain of the function or command it was given to."""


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


class DataError(ReschedError, ValueError):
    """Files on disk (dataset shards, training runs, caches) were made by other settings, format or case."""


class StorageError(ReschedError, RuntimeError):
    """The database is unreachable or a statement failed."""


class EnsembleError(ReschedError):
    """A models directory is missing, damaged, or made for another case or format."""


class SolverError(ReschedError, RuntimeError):
    """HiGHS refused a model, a basis or a call on a model in the wrong mode."""


class EpisodeError(ReschedError, RuntimeError):
    """A closed-loop episode ended without a schedule where only a whole episode can be scored."""


class UsageError(ReschedError, RuntimeError):
    """A call that cannot work in this setting: an optional package is missing, or a result has no decision."""


class ReloadBusy(ReschedError):
    """A reload was asked for while one is running."""


class Refused(ReschedError):
    """No solver slot: ``reason`` is ``queue_full`` or ``deadline``; ``retry_after`` in whole seconds (>= 1)."""

    def __init__(self, reason: str, detail: str, retry_after: int):
        super().__init__(detail)
        self.reason, self.detail, self.retry_after = reason, detail, retry_after


class BodyTooLarge(ReschedError):
    """A request body passed the size limit while it streamed in (a declared length is refused before)."""
