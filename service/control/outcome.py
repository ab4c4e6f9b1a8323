"""What one control call answers: :class:`ControlResult` with its :class:`ControlStatus`, and the
:class:`Attempt` of every solve it made, named by the sources below (``network:<rank>`` for a member)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

from service.control.polish import Polish, Quality
from service.control.predictor import InDistribution
from service.control.streams import DEFAULT_STREAM
from service.errors import UsageError
from service.mpc.results import MpcResult
from service.mpc.state import Decision

FALLBACK = "fallback:"  # the prefix of every answer the ladder started: no network gave a feasible plan
SHIFT, KEEP_ORDER, MILP = FALLBACK + "shift", FALLBACK + "keep_order", FALLBACK + "milp"
PLANNED_ORDER = "+planned_order"  # after network:<rank>: that member's compositions in the planned train order
POLISH, RELAXATION, DESCENT = "polish", "bound:lp_relaxation", "descent"  # attempts of the certificate and polish
NOT_LP = frozenset({"infer", MILP, POLISH, RELAXATION, DESCENT})  # attempts that are not one fixed-integer LP solve


@dataclass(frozen=True)
class Attempt:
    """One solve: which candidate, its status, wall time (s), simplex iterations and objective."""

    source: str
    status: str
    time: float
    iterations: int = 0
    objective: float | None = None


class ControlStatus(StrEnum):
    """What one control call produced (the served controller's and every closed-loop controller's answer).
    Only ``ok`` carries a schedule."""

    OK = "ok"
    INFEASIBLE = "infeasible"  # every rung solved to infeasibility: no schedule satisfies the constraints
    BUDGET_EXHAUSTED = "budget_exhausted"  # the time budget ran out before any rung found a schedule


@dataclass(frozen=True)
class ControlResult:
    status: ControlStatus
    source: str | None  # "network:<rank>" or a fallback name; None without a schedule
    result: MpcResult | None
    attempts: tuple[Attempt, ...]
    networks_tried: int
    model_version: str
    timings: dict[str, float] = field(default_factory=dict)  # s per stage: validate, assemble, reduce, infer, solve
    reason: str | None = None
    quality: Quality | None = None  # None without a schedule
    polish: Polish | None = None
    stream: str = DEFAULT_STREAM
    in_distribution: InDistribution | None = None  # None without an ensemble or a fitted distribution

    @property
    def rank(self) -> int | None:
        if not self.source or not self.source.startswith("network:"):
            return None
        return int(self.source.split(":")[1].split("+")[0])

    @property
    def objective(self) -> float | None:
        return None if self.result is None else self.result.objective

    def decision(self) -> Decision:
        if self.result is None:
            raise UsageError(f"a {self.status} control result carries no decision")
        return self.result.decision()
