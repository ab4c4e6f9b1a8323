"""Request and response bodies of the API (pydantic v2). Shapes that depend on the network are checked in codec.

Axes: ``P`` directional platforms of the line (outbound ``p = 0..S-1`` from the depot terminal, inbound
``p = S..P-1`` back, see ``GET /network``); ``h`` the two history services (local ``k = 0, 1``) at each
platform; ``N`` the horizon (services per platform in the window). Times in seconds from the case's time
origin (``GET /network``: ``timetable.time_origin``) or, since api 1.2, ISO 8601 times with a UTC offset (the
codec converts them with the case's clock on the request's service day); passengers in passengers, rates in
passengers per second.
"""

from __future__ import annotations

import math
import re
from datetime import date, datetime
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, PlainValidator, WithJsonSchema
from pydantic_core import PydanticCustomError

MAX_TIME = 864_000.0  # s: ten days after the time origin bounds every time a client may send
MAX_PAX = 1_000_000.0
MAX_RATE = 1_000.0  # pax/s at one platform

Time = Annotated[float, Field(ge=0, le=MAX_TIME, allow_inf_nan=False)]
#: An ISO 8601 date and time with a UTC offset (``Z`` or ``+08:00``), fractions of a second allowed (to 1 us).
ISO_PATTERN = r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d{1,6})?(Z|[+-]\d\d:\d\d)$"
_ISO = re.compile(ISO_PATTERN)


def _time_in(v: object) -> float | str:
    """Seconds (a number in ``[0, MAX_TIME]``) or an ISO time with offset: one check, one message naming both
    forms (a pydantic union would answer two errors per bad value, one per member)."""
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        if math.isfinite(v) and 0 <= v <= MAX_TIME:
            return float(v)
        raise PydanticCustomError(
            "time_range",
            "bad value {value}: seconds must be finite and in [0, {top}]",
            {"value": repr(v), "top": f"{MAX_TIME:g}"},
        )
    if isinstance(v, str) and len(v) <= 40 and _ISO.match(v):
        try:
            datetime.fromisoformat(v)
        except ValueError:
            raise PydanticCustomError(
                "time_calendar", "bad value {value}: not a date and time of the calendar", {"value": repr(v)}
            ) from None
        return v
    raise PydanticCustomError(
        "time_form",
        "bad value {value}: expected seconds from the time origin (a number) or "
        "an ISO 8601 time with UTC offset such as 2026-12-16T06:36:00.250+08:00",
        {"value": f"{v!r:.48}"},
    )


#: A time of the request: seconds from the time origin, or an ISO time with offset (api 1.2); a pair may mix both.
TimeIn = Annotated[
    float | str,
    PlainValidator(_time_in),
    WithJsonSchema(
        {
            "anyOf": [
                {"type": "number", "minimum": 0, "maximum": MAX_TIME},
                {"type": "string", "pattern": ISO_PATTERN, "maxLength": 40, "format": "date-time"},
            ]
        }
    ),
]
TRIP_PATTERN = r"^[A-Za-z0-9]{1,32}-\d{4,6}$"
Duration = Annotated[float, Field(ge=0, le=MAX_TIME, allow_inf_nan=False)]
Pax = Annotated[float, Field(ge=0, le=MAX_PAX, allow_inf_nan=False)]
Rate = Annotated[float, Field(ge=0, le=MAX_RATE, allow_inf_nan=False)]
Units = Annotated[int, Field(ge=0, le=64)]
STREAM_PATTERN = r"^[A-Za-z0-9._:\-]+$"
STREAM_MAX = 64


# Strict types: a number sent as a string ("35") or a boolean sent for a number is refused (422), not coerced.
# Integers are accepted for floats. Dates come as JSON strings, so service_day alone is parsed laxly.
STRICT = ConfigDict(extra="forbid", strict=True)


# One value per history service (h = 0, 1). Aliases, not a function: a type checker reads them.
TimePair = Annotated[list[TimeIn], Field(min_length=2, max_length=2)]
TripPair = Annotated[list[Annotated[str, Field(pattern=TRIP_PATTERN)] | None], Field(min_length=2, max_length=2)]
DurationPair = Annotated[list[Duration], Field(min_length=2, max_length=2)]
PaxPair = Annotated[list[Pax], Field(min_length=2, max_length=2)]
UnitsPair = Annotated[list[Units], Field(min_length=2, max_length=2)]


class LineStateIn(BaseModel):
    """One line at the window start: the two history services at every platform, waiting passengers, forecast."""

    model_config = STRICT

    line: str = Field(description="line code as in GET /network (e.g. LC, L13, L8)", max_length=32)
    departure: list[TimePair] = Field(
        description="realised departures of the two history services (s from the time origin, or ISO 8601 times "
        "with offset); axes [P, 2]: platform p, history service h = 0 (older), 1 (latest); increasing "
        "along h"
    )
    arrival: list[TimePair] = Field(
        description="realised arrivals of the history services (s or ISO times); axes [P, 2]; arrival <= departure"
    )
    trip: list[TripPair] | None = Field(
        None,
        description="trip ids of the history services, as answers name them (e.g. LC-0037); axes [P, 2]; "
        "optional, null entries allowed: each one given must be the trip the server expects at "
        "(p, h) in s0's window (else 422 naming the entry)",
    )
    running: list[DurationPair] = Field(
        description="running time from platform p to p+1 of the history services (s; 0 at p = P-1); axes [P, 2]"
    )
    units: list[UnitsPair] = Field(
        description="composition of the history services (units per train); axes [P, 2]; "
        "within the case's units range except at p = P-1"
    )
    boarded: list[PaxPair] = Field(description="passengers boarded at departure (pax); axes [P, 2]")
    arrived: list[PaxPair] = Field(description="passengers on board arriving from p-1 (pax); axes [P, 2]")
    transferred: list[PaxPair] = Field(description="passengers transferring in from other lines (pax); axes [P, 2]")
    waiting: list[Pax] = Field(
        description="passengers waiting at the scheduled departure of local service 0 (pax); axes [P]"
    )
    planned_arrival: list[TimePair] = Field(
        description="planned arrivals of local services N and N+1 (s or ISO times), the terminal coupling; axes "
        "[P, 2]; increasing"
    )
    depot: int = Field(
        ge=-10_000,
        le=10_000,
        description="units available to the window: in the depot or due back from window runs "
        "(units); may be negative by up to the units of the history runs at the last "
        "platform, which the model counts as back",
    )
    rates: list[list[Rate]] | None = Field(
        None,
        description="forecast passenger arrival rates (pax/s) before local services k = 0..N; axes [P, N+1]; "
        "absent: the expected rates of the case's built-in demand profile",
    )


class RescheduleRequest(BaseModel):
    """The network state at one control step (every line) and optional idempotency key and service day."""

    model_config = STRICT

    request_id: str | None = Field(
        None,
        min_length=1,
        max_length=128,
        pattern=r"^[A-Za-z0-9._:\-]+$",
        description="idempotency key: the same id with the same body returns the stored answer; "
        "with a different body it is a 409",
    )
    s0: int = Field(ge=0, le=100_000, description="global service index of local service 0 at platform 0 of every line")
    horizon: int | None = Field(
        None,
        description="N, services per platform in the window; must equal the server's "
        "(GET /network: horizon); absent: the server's",
    )
    service_day: Annotated[date | None, Field(strict=False)] = Field(
        None,
        description="the service day (YYYY-MM-DD) of the ISO times in the answer and the day whose time "
        "origin the request's ISO times are counted from; absent: the service day in the case's "
        "time zone when the request is received (a day starts at time_origin local time, so 02:00 "
        "belongs to the previous day)",
    )
    stream: str | None = Field(
        None,
        min_length=1,
        max_length=STREAM_MAX,
        pattern=STREAM_PATTERN,
        description="dispatch stream this state belongs to: each stream keeps its own warm start (LP basis and "
        "previous plan). Absent: the X-Resched-Stream header, else the stream 'default'",
    )
    lines: list[LineStateIn] = Field(
        min_length=1, max_length=64, description="one entry per line of the network, any order, each once"
    )


# ------------------------------------------------------------------------------------------------ responses
# Answers are rendered by orjson from plain dicts (speed); these models are their contract: the OpenAPI document
# shows them and the tests validate every answer against them (``extra="forbid"`` catches an undocumented key).


class _Out(BaseModel):
    model_config = ConfigDict(extra="forbid")


Iso = Annotated[
    str,
    Field(
        description="ISO 8601 local time of the case's zone with UTC offset, to the millisecond "
        "(the same instant as the seconds beside it)",
        examples=["2026-12-16T06:36:00.250+08:00"],
    ),
]
TripId = Annotated[
    str,
    Field(
        description="trip id: line code and global service number, e.g. LC-0123; the same "
        "physical run on every platform and in every answer",
        examples=["LC-0037"],
    ),
]


class AttemptOut(_Out):
    source: str = Field(
        description="network:<rank>, network:<rank>+planned_order (that member's compositions in the planned "
        "train order), fallback:shift, fallback:keep_order, fallback:milp, infer, bound:lp_relaxation, descent or polish"
    )
    status: str = Field(description="solver status (optimal, infeasible, time_limit, ...) or an error")
    time_s: float = Field(description="wall time of the attempt (s)")
    iterations: int = Field(description="simplex iterations")
    objective: float | None = Field(description="objective of a feasible attempt (linear cost index)")


class PolishOut(_Out):
    outcome: str = Field(
        description="improved (the MILP found a cheaper schedule: it is the answer), unchanged, "
        "failed (the MILP raised or found nothing: the plan stands) or skipped"
    )
    time_s: float = Field(description="wall time of the polish (s)")
    improvement: float = Field(description="objective decrease over the plan it started from (linear cost index)")
    improvement_pct: float = Field(description="the same in % of that plan's objective")
    reason: str | None = Field(description="why it was skipped or failed")
    descent_moves: int = Field(
        0,
        description="moves (one train's units or one return, a unit moved to the next "
        "train, or +-1 unit on a block of consecutive trains) kept by the "
        "descent before the MILP, each one proven cheaper by its LP",
    )
    descent_improvement: float = Field(0.0, description="objective decrease by those moves (linear cost index)")


class Provenance(_Out):
    source: str | None = Field(
        description="network:<rank> (0 = best; network:<rank>+planned_order: that member's compositions in the "
        "planned train order, when no member's own plan was feasible or the scan found them cheapest), a plan the "
        "scan checked beside the "
        "networks' (demand:load@<factor>, demand:line, uniform:<units> built from "
        "the state's demand; shift, the stream's previous plan) or "
        "fallback:<rung>, with +descent when the descent improved it and +polish "
        "when the MILP polish did; null without a schedule"
    )
    rank: int | None = Field(description="rank of the winning ensemble member, null for another plan or a fallback")
    networks_tried: int = Field(description="ensemble members whose LP was solved")
    ensemble_size: int
    attempts: list[AttemptOut]
    model_version: str
    polish: PolishOut | None = Field(None, description="what the MILP polish did; null without a schedule")


class InDistributionOut(_Out):
    """Whether the state looks like the networks' training data (docs/service.md, "Out of distribution")."""

    score: float = Field(
        description="mean distance of the reduced state's features outside the band [q0.5 %, "
        "q99.5 %] of the training states of the same part of the day, in band widths"
    )
    threshold: float = Field(
        description="the score above which the state is out: the 99th percentile of the "
        "held-out training states' scores"
    )
    verdict: Literal["in", "out"] = Field(
        description="out: the networks never saw a state like it, so their plans "
        "are less to be trusted (the LP, descent and polish still run)"
    )
    block: str | None = Field(
        None,
        description="the block of features furthest outside (waiting, depot, time, "
        "rates, units); null when every feature is inside its band",
    )


class QualityOut(_Out):
    """How far the schedule is proven to be from the optimum of this state's MILP at most."""

    objective: float = Field(description="linear cost index of the schedule (the MPC objective)")
    bound: float | None = Field(
        description="best proven lower bound on the objective of any schedule of this state; "
        "null when none was found within the budget"
    )
    certified_gap_pct: float | None = Field(
        description="(objective - bound) / objective * 100: the answer is proven "
        "within this many % of the optimum; null without a bound"
    )
    bound_source: str | None = Field(
        description="milp (the dual bound of the polish or MILP fallback) or "
        "lp_relaxation (the optimum of the MILP's LP relaxation)"
    )
    in_distribution: InDistributionOut | None = Field(
        None,
        description="whether the state lies inside the "
        "networks' training distribution; null without an ensemble "
        "or a fitted distribution (an older manifest)",
    )
    extended: str | None = Field(
        None,
        description="why the polish went on past RESCHED_POLISH_S (the certified gap "
        "was above RESCHED_POLISH_TARGET_GAP at the cap) and how it ended; "
        "null when it did not",
    )


class Timings(_Out):
    queue: float | None = Field(None, description="wait in the admission queue for a solver worker (s)")
    convert: float = Field(description="request-id lookup and the request body to the domain state (s)")
    # "validate" would shadow BaseModel.validate: the attribute has another name, the JSON key is the stage's.
    validate_s: float = Field(alias="validate", description="the validator on the state (s)")
    assemble: float = Field(description="the LP/MILP arrays and loading them into HiGHS (s)")
    reduce: float = Field(description="the ensemble's state reduction and normalisation (s; 0 without an ensemble)")
    infer: float = Field(description="the networks' forward passes and decoding (s)")
    solve: float = Field(description="every LP/MILP attempt (s)")
    persist: float | None = Field(None, description="storing request and decision (s); null in a stored copy")
    total: float | None = Field(None, description="whole request in the server (s); null in a stored copy")


class LineDecision(_Out):
    line: str
    trip: list[TripId] = Field(description="the trip leaving each platform now (local service 2); axes [P]")
    departure: list[float] = Field(
        description="departure of that trip from platform p (s from the time origin, rounded to 1e-3 s); axes [P]"
    )
    departure_iso: list[Iso] = Field(description="the same as local ISO 8601 times with UTC offset; axes [P]")
    arrival: list[float] = Field(description="arrival (s); axes [P]")
    running: list[float] = Field(description="running time to p+1 (s); axes [P]")
    units: int = Field(description="composition of the new trip leaving platform 0 (units)")
    trip_units: list[int] = Field(description="composition of the trip leaving each platform (units); axes [P]")


class LineScheduleOut(_Out):
    line: str
    first_service: list[int] = Field(description="global service index of local service 0 per platform; axes [P]")
    trip: list[list[TripId]] = Field(description="trip id of the run serving (p, k); axes [P, N]")
    departure: list[list[float]] = Field(description="rescheduled departures (s, rounded to 1e-3 s); axes [P, N]")
    arrival: list[list[float]] = Field(description="rescheduled arrivals (s); axes [P, N]")
    departure_iso: list[list[Iso]] = Field(description="departures as local ISO times with offset; axes [P, N]")
    arrival_iso: list[list[Iso]] = Field(description="arrivals as local ISO times with offset; axes [P, N]")
    units: list[list[int]] = Field(description="composition of the run serving (p, k) (units); axes [P, N]")
    free_units: list[int] | None = Field(
        None, description="internals=true only: origin composition of the free services k = 2..N-1 (units); axes [N-2]"
    )
    order: list[list[int]] | None = Field(
        None,
        description="internals=true only: train-order bits of the "
        "depot-return candidates (earliest run first) of the "
        "free services; axes [N-2, C]",
    )


class DecisionOut(_Out):
    """What to apply now (local service 2 on every platform); the core's value is ``mpc.state.Decision``."""

    lines: list[LineDecision]


class ScheduleOut(_Out):
    lines: list[LineScheduleOut]


class RescheduleDecisionResponse(_Out):
    """``view=decision``: what to apply now, the provenance and the ids (no ``schedule``)."""

    api_version: str
    view: Literal["decision", "full"] = Field(description="the view of this answer (query parameter view)")
    schedule_id: str
    request_id: str | None
    status: Literal["ok", "infeasible", "budget_exhausted"] = Field(
        description="ok (a schedule), infeasible (no schedule satisfies the constraints) or budget_exhausted "
        "(none found within the time budget)"
    )
    reason: str | None = Field(description="why there is no schedule; null when status is ok")
    s0: int
    horizon: int
    state_time: float = Field(description="latest history departure of the state (s from the time origin)")
    state_time_iso: Iso
    service_day: date = Field(description="the service day of the ISO times (starts at time_origin local time)")
    time_zone: str = Field(description="IANA zone of the ISO times (GET /network: timetable.time_zone)")
    objective: float | None = Field(description="linear cost index of the schedule (the MPC objective)")
    model_version: str
    stream: str = Field("default", description="the dispatch stream the state was answered in")
    quality: QualityOut | None = Field(None, description="the certified quality of the schedule; null without one")
    provenance: Provenance
    timings: Timings
    decision: DecisionOut | None = Field(description="local service 2 on every platform: what to apply now")
    replayed: bool = Field(False, description="true when this is the stored answer of an earlier request")


class RescheduleResponse(RescheduleDecisionResponse):
    """``view=full`` (default): the decision and the whole rescheduled window."""

    schedule: ScheduleOut | None = Field(description="the whole rescheduled window")


class FieldError(_Out):
    field: str = Field(description="where, e.g. lines[0] (LC).boarded[3][1]")
    message: str
    line: str | None = Field(None, description="line code, when the error is in one line")
    line_index: int | None = Field(None, description="position of the line in the request's lines")
    name: str | None = Field(None, description="the field's name inside the line")
    index: list[int] | None = Field(None, description="array index inside the field")


class ProblemDetails(_Out):
    """A problem document (RFC 9457, application/problem+json)."""

    type: str = Field(
        description="stable URI reference of the problem type; GET it for a description",
        examples=["/problems/invalid-state"],
    )
    title: str
    status: int
    detail: str
    instance: str | None = Field(None, description="the path of the request")
    api_version: str
    errors: list[FieldError] | None = Field(None, description="one entry per bad field (validation problems)")


class ProblemType(_Out):
    """What ``GET /problems/{slug}`` answers: the meaning of a problem type."""

    type: str
    title: str
    status: int
    description: str
    counted_as: str | None = Field(description="outcome label of resched_requests_total for POST /reschedule")


# ------------------------------------------------------------------------------------------------ reference


class StationOut(_Out):
    code: str
    name: str


class TransferOut(_Out):
    line: str
    platform: int
    from_line: str
    from_platform: int


class LineOut(_Out):
    code: str
    name: str
    stations: list[StationOut]
    platforms: int = Field(description="P, directional platforms (outbound from the depot terminal, then inbound)")
    platform_labels: list[str] = Field(description="station code and direction (> outbound, < inbound); axes [P]")
    has_demand: list[bool] = Field(description="false on the two arrival-only terminal platforms; axes [P]")
    depot_station: str
    return_lag: list[int] = Field(description="free depot-return candidates (runs j - lag), descending")
    shapes: dict[str, list[int]] = Field(description="the shape of every array a client sends for this line")


class TimetableOut(_Out):
    interval_s: float
    first_departure_s: float
    planned_dwell_s: float
    services: int = Field(description="services per platform in a day: s0 must be below services - N")
    time_origin: str = Field(description="HH:MM local clock time of t = 0; a service day starts then")
    time_zone: str = Field(description="IANA time zone of the local clock", examples=["Asia/Shanghai"])


class NetworkOut(_Out):
    api_version: str
    name: str
    digest: str = Field(description="sha256 of the case data the models were made for")
    horizon: int
    history: int
    time_origin: str = Field(description="HH:MM local clock time of t = 0 (also in timetable)")
    time_zone: str = Field(description="IANA time zone of every ISO time (also in timetable)")
    lines: list[LineOut]
    timetable: TimetableOut
    units_range: list[int]
    baseline_units: int
    transfers: list[TransferOut]


class ReloadOut(_Out):
    result: Literal["ok", "failed"]
    at: str = Field(description="when the reload finished (ISO 8601 with offset)")
    version: str | None = Field(description="the version of the set that was loaded, when it loaded")
    error: str | None
    seconds: float = Field(description="load, verify and warm time (s)")


class ModelsOut(_Out):
    api_version: str
    state: Literal["loading", "warming", "ready", "failed"]
    error: str | None
    version: str
    size: int
    empty: bool
    reason: str | None
    models_dir: str = Field(description="the models directory's name (no absolute path)")
    reload: ReloadOut | None = Field(None, description="the last hot reload (POST /models/reload or SIGHUP), if any")
    manifest: dict = Field(description="the ensemble's manifest.json ({} for the empty ensemble)")


class Health(_Out):
    api_version: str
    status: Literal["alive"]


class Readiness(_Out):
    api_version: str
    ready: bool
    models: str
    database: bool
    error: str | None
