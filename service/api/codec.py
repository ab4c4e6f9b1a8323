"""Conversions at the API edge: request body <-> domain state, control result -> response body.

Pure functions of the network and the values: the only place where the API's names and the core's arrays
meet. :func:`to_state` converts a request (refusing only what cannot be converted); :func:`invalid_state` maps
the validator's violations to one 422 :class:`ProblemError` listing each bad field by line, field and index.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from datetime import date, datetime, timezone

import numpy as np

from service.api.problems import ProblemError
from service.api.request_forms import TIME_FIELDS, seconds_of, trip_violations
from service.api.schemas import MAX_TIME, NetworkOut, RescheduleRequest
from service.api.version import API_VERSION
from service.control.outcome import ControlResult
from service.errors import StateError, Violation
from service.mpc.problem import return_index
from service.mpc.rounding import round_schedule
from service.mpc.state import HISTORY, Decision, Integers, LineState, MpcState
from service.mpc.validation import PAIR_FIELDS
from service.network.case import Network
from service.network.demand import Demand
from service.network.trips import trip_ids

log = logging.getLogger("resched.api")
PAIRS = PAIR_FIELDS
MAX_ERRORS = 50
#: Seconds after ``t = 0`` of the service day that answers may name: a request's times (up to MAX_TIME) and its
#: window beyond them, with room to spare.
DAY_SPAN_S = 2 * MAX_TIME


def _entry(v: Violation, line_index: int | None) -> dict:
    """The problem+json entry of one violation; ``line_index`` is the line's position in the request."""
    field = v.path(line_index) if line_index is not None else v.field + "".join(f"[{i}]" for i in v.index)
    return {"field": field, "line": v.line, "name": v.field, "index": list(v.index), "message": v.message}


def _problem(entries: list[dict]) -> ProblemError:
    first = entries[0]
    detail = f"{first['field']}: {first['message']}" + (f" (and {len(entries) - 1} more)" if len(entries) > 1 else "")
    return ProblemError(
        422, "invalid-state", "The state does not fit the network", detail, "invalid", errors=entries[:MAX_ERRORS]
    )


def invalid_state(req: RescheduleRequest, exc: StateError) -> ProblemError:
    """The 422 problem of a request whose state the core refused: one entry per violation, each named by the
    request's line index. A refusal from outside the validator (no violations) is one entry naming the state."""
    where: dict[str, int] = {}
    for i, ls in enumerate(req.lines):
        where.setdefault(ls.line, i)
    found: Sequence[Violation] = exc.violations or [Violation("state", None, (), str(exc))]
    return _problem([_entry(v, where.get(v.line) if v.line else None) for v in found])


def to_state(
    network: Network, req: RescheduleRequest, horizon: int, expected: Demand, day: date | None = None
) -> MpcState:
    """The domain state of a request, lines put in network order; :class:`ProblemError` 422 when it cannot be built.

    ``day`` is the service day whose ``t = 0`` the request's ISO times are counted from (the answer's; default the
    request's ``service_day``, else today's in the case's zone). Only what
    stops the conversion is checked here (the horizon this server runs, a service day the clock can represent, line
    codes, ragged rates, ISO times of another day, history trip ids that are not the expected runs); every rule on
    the values is the validator's (:mod:`service.mpc.validation`), which the controller runs.
    """
    errors: list[dict] = []
    N = horizon
    if req.horizon is not None and req.horizon != horizon:
        errors.append(
            _entry(Violation("horizon", None, (), f"bad value {req.horizon} (this server runs N = {horizon})"), None)
        )
    if req.service_day is not None and not network.clock.represents(req.service_day, DAY_SPAN_S):
        errors.append(
            _entry(
                Violation(
                    "service_day",
                    None,
                    (),
                    f"bad value {req.service_day.isoformat()} (the case's "
                    f"clock cannot represent its times: the day and the {DAY_SPAN_S / 86400:g} "
                    "days after it must lie within the years 1 to 9999)",
                ),
                None,
            )
        )
    codes = [ln.code for ln in network.lines]
    given: dict[str, int] = {}
    for i, ls in enumerate(req.lines):
        if ls.line not in codes:
            errors.append(
                _entry(Violation("line", ls.line, (), f"unknown line {ls.line!r}; the network has {codes}"), i)
            )
        elif ls.line in given:
            errors.append(
                _entry(
                    Violation("line", ls.line, (), f"line {ls.line!r} given twice (also lines[{given[ls.line]}])"), i
                )
            )
        else:
            given[ls.line] = i
    if not any(e["name"] == "line" for e in errors):
        errors += [
            _entry(Violation("lines", c, (), f"line {c!r} missing; the network has {codes}"), None)
            for c in codes
            if c not in given
        ]
    for ln in network.lines:
        rows = req.lines[given[ln.code]].rates if ln.code in given else None
        if rows is not None and len({len(r) for r in rows}) > 1:
            bad = next(p for p, r in enumerate(rows) if len(r) != len(rows[0]))
            errors.append(
                _entry(
                    Violation(
                        "rates",
                        ln.code,
                        (bad,),
                        f"row {bad} has {len(rows[bad])} values, "
                        f"row 0 has {len(rows[0])} (expected [{ln.platforms}, {N + 1}])",
                    ),
                    given[ln.code],
                )
            )
    if errors:
        raise _problem(errors)

    if day is None:
        day = req.service_day or network.clock.service_day(datetime.now(timezone.utc))
    lines = []
    for ln in network.lines:
        i = given[ln.code]
        ls = req.lines[i]
        arr = {
            f: np.asarray(getattr(ls, f), dtype=int if f == "units" else float).reshape(-1, HISTORY)
            for f in PAIRS
            if f not in TIME_FIELDS
        }
        for f in TIME_FIELDS:
            seconds, off_day = seconds_of(network, day, ln.code, f, getattr(ls, f))
            arr[f] = seconds.reshape(-1, HISTORY)
            errors += [_entry(v, i) for v in off_day]
        if ls.trip is not None:
            first = network.window_start(ln.index, req.s0)
            runs = np.asarray(trip_ids(ln.code, first[:, None] + np.arange(HISTORY)[None, :]))
            errors += [_entry(v, i) for v in trip_violations(ln.code, req.s0, ls.trip, runs)]
        if ls.rates is None:
            rates = expected.window(ln.index, network.window_start(ln.index, req.s0), N + 1)
        else:
            rates = np.asarray(ls.rates, dtype=float).reshape(len(ls.rates), -1 if ls.rates else 0)
        lines.append(
            LineState(
                departure=arr["departure"],
                arrival=arr["arrival"],
                running=arr["running"],
                units=arr["units"],
                boarded=arr["boarded"],
                arrived=arr["arrived"],
                transferred=arr["transferred"],
                waiting=np.asarray(ls.waiting, dtype=float),
                planned_arrival=arr["planned_arrival"],
                depot=int(ls.depot),
                rates=rates,
            )
        )
    if errors:
        raise _problem(errors)
    return MpcState(int(req.s0), int(N), tuple(lines))


def network_body(network: Network, horizon: int) -> NetworkOut:
    """The ``GET /network`` body: what a client needs to build requests and read answers."""
    N, ops, tt = horizon, network.operations, network.timetable
    lines = []
    for ln in network.lines:
        P = ln.platforms
        lines.append(
            {
                "code": ln.code,
                "name": ln.name,
                "stations": [{"code": c, "name": n} for c, n in zip(ln.station_codes, ln.station_names)],
                "platforms": P,
                "platform_labels": [ln.platform_label(p) for p in range(P)],
                "has_demand": ln.has_demand.tolist(),
                "depot_station": ln.depot_station,
                "return_lag": list(ln.return_lag),
                "shapes": {f: [P, HISTORY] for f in PAIRS}
                | {"trip": [P, HISTORY], "waiting": [P], "rates": [P, N + 1], "depot": []},
            }
        )
    return NetworkOut.model_validate(
        {
            "api_version": API_VERSION,
            "name": network.name,
            "digest": network.digest,
            "horizon": N,
            "history": HISTORY,
            "time_origin": tt.time_origin,
            "time_zone": tt.time_zone,
            "lines": lines,
            "timetable": {
                "interval_s": tt.interval,
                "first_departure_s": tt.first_departure,
                "planned_dwell_s": tt.planned_dwell,
                "services": tt.services,
                "time_origin": tt.time_origin,
                "time_zone": tt.time_zone,
            },
            "units_range": [ops.units_min, ops.units_max],
            "baseline_units": ops.baseline_units,
            "transfers": [
                {
                    "line": network.lines[t.line].code,
                    "platform": t.platform,
                    "from_line": network.lines[t.src_line].code,
                    "from_platform": t.src_platform,
                }
                for t in network.transfers
            ],
        }
    )


def state_to_body(
    network: Network,
    state: MpcState,
    request_id: str | None = None,
    rates: bool = True,
    service_day: date | None = None,
) -> dict:
    """The request body of a domain state (the dispatch simulator and the shipped example use this)."""
    lines = []
    for ln, ls in zip(network.lines, state.lines):
        d = {"line": ln.code} | {f: np.asarray(getattr(ls, f)).tolist() for f in PAIRS}
        d["units"] = np.asarray(ls.units).astype(int).tolist()
        d["waiting"] = np.asarray(ls.waiting).tolist()
        d["depot"] = int(ls.depot)
        if rates:
            d["rates"] = np.asarray(ls.rates).tolist()
        lines.append(d)
    body = {"s0": int(state.s0), "horizon": int(state.horizon), "lines": lines}
    if request_id is not None:
        body["request_id"] = request_id
    if service_day is not None:
        body["service_day"] = service_day.isoformat()
    return body


def clock_time_body(network: Network, body: dict, day: date) -> dict:
    """A request body in the api 1.2 forms: its times as ISO times (to the millisecond) on ``day`` and its
    history's trip ids (the OpenAPI example; a dispatch system sends the same)."""
    lines = []
    for ln in body["lines"]:
        m = next(i for i, x in enumerate(network.lines) if x.code == ln["line"])
        first = network.window_start(m, int(body["s0"]))
        lines.append(
            ln
            | {f: iso_times(network, day, np.asarray(ln[f], float)) for f in TIME_FIELDS}
            | {"trip": trip_ids(ln["line"], first[:, None] + np.arange(HISTORY)[None, :])}
        )
    return body | {"service_day": day.isoformat(), "lines": lines}


def integers_from_body(network: Network, body: dict) -> Integers:
    """The integer decisions of a response body's schedule (lines in network order)."""
    by = {d["line"]: d for d in body["schedule"]["lines"]}
    lines = [by[ln.code] for ln in network.lines]
    return Integers(
        units=tuple(np.asarray(d["free_units"], int) for d in lines),
        order=tuple(np.asarray(d["order"], int).reshape(len(d["free_units"]), -1) for d in lines),
    )


def decision_from_body(network: Network, body: dict) -> Decision:
    """The :class:`Decision` of a response body (lines in network order)."""
    by = {d["line"]: d for d in body["decision"]["lines"]}
    lines = [by[ln.code] for ln in network.lines]
    return Decision(
        departure=tuple(np.asarray(d["departure"], float) for d in lines),
        arrival=tuple(np.asarray(d["arrival"], float) for d in lines),
        running=tuple(np.asarray(d["running"], float) for d in lines),
        units=tuple(int(d["units"]) for d in lines),
    )


# ------------------------------------------------------------------------------------------------ responses

TIME_DECIMALS = 3  # times and durations in answers are whole milliseconds (service.mpc.rounding)


def round_times(a) -> list:
    """Seconds rounded to ``TIME_DECIMALS`` (1 ms) as nested lists: the LP's noise (``8639.999999999``) goes.

    The schedule's times are put on the grid by :func:`service.mpc.rounding.round_schedule`, which keeps every
    timing rule; this is for values that are already on it or that no rule binds. A dispatch system that applies
    and reports these times (or whole seconds) keeps the next state solvable: the LP leaves out rows made only of
    history values and projects known arrivals within the validator's slack (docs/model.md (9);
    ``tests/mpc/test_resolution.py`` runs closed loops reported at 1 s, 1e-3 s and 1e-6 s).
    """
    return np.round(np.asarray(a, float), TIME_DECIMALS).tolist()


def iso_times(network: Network, day: date, seconds: np.ndarray) -> list:
    """ISO 8601 local times (to the millisecond, with UTC offset) of ``seconds`` from the time origin on ``day``:
    the same instants as the seconds beside them, so a client may send either back (api 1.2)."""
    return network.clock.iso(day, seconds, unit="ms")


def quality_body(cr: ControlResult) -> dict | None:
    q = cr.quality
    if q is None:
        return None
    d = cr.in_distribution
    return {
        "objective": q.objective,
        "bound": q.bound,
        "certified_gap_pct": q.certified_gap_pct,
        "bound_source": None if q.bound_source is None else q.bound_source.value,
        "in_distribution": None
        if d is None
        else {"score": d.score, "threshold": d.threshold, "verdict": d.verdict.value, "block": d.block},
        "extended": None if cr.polish is None else cr.polish.extended,
    }


def polish_body(cr: ControlResult) -> dict | None:
    p = cr.polish
    if p is None:
        return None
    return {
        "outcome": p.outcome.value,
        "time_s": round(p.time_s, 6),
        "improvement": p.improvement,
        "improvement_pct": p.improvement_pct,
        "reason": p.reason,
        "descent_moves": p.descent_moves,
        "descent_improvement": p.descent_improvement,
    }


def response_body(
    network: Network,
    state: MpcState,
    cr: ControlResult,
    schedule_id: str,
    request_id: str | None,
    day: date,
    ensemble_size: int,
    timings: dict,
) -> dict:
    """The stored answer of a control result (``timings`` in s per stage): the full view with the solver's
    integers (``free_units``, ``order``), from which :mod:`service.api.views` renders what a client asked for."""
    state_time = round(float(max(np.asarray(ls.departure).max() for ls in state.lines)), TIME_DECIMALS)
    attempts = [
        {
            "source": a.source,
            "status": a.status,
            "time_s": round(a.time, 6),
            "iterations": a.iterations,
            "objective": a.objective,
        }
        for a in cr.attempts
    ]
    body = {
        "api_version": API_VERSION,
        "schedule_id": schedule_id,
        "request_id": request_id,
        "status": cr.status.value,
        "reason": cr.reason,
        "s0": state.s0,
        "horizon": state.horizon,
        "state_time": state_time,
        "state_time_iso": iso_times(network, day, np.array([state_time]))[0],
        "service_day": day.isoformat(),
        "time_zone": network.timetable.time_zone,
        "objective": cr.objective,
        "model_version": cr.model_version,
        "stream": cr.stream,
        "quality": quality_body(cr),
        "provenance": {
            "source": cr.source,
            "rank": cr.rank,
            "networks_tried": cr.networks_tried,
            "ensemble_size": ensemble_size,
            "attempts": attempts,
            "model_version": cr.model_version,
            "polish": polish_body(cr),
        },
        "timings": {k: None if v is None else round(float(v), 6) for k, v in timings.items()},
        "decision": None,
        "schedule": None,
        "replayed": False,
    }
    if cr.result is None or cr.result.lines is None or cr.result.integers is None:
        return body
    dec = cr.decision()
    decision, schedule = [], []
    for m, (ln, sch) in enumerate(zip(network.lines, cr.result.lines)):
        first = np.asarray(sch.first).astype(np.int64)  # [P] global service of local 0
        N = np.asarray(sch.departure).shape[1]
        units = np.asarray(sch.units).astype(int)
        order = np.asarray(cr.result.integers.order[m])
        on_grid = round_schedule(network, m, state.lines[m], sch, order, return_index(ln, N))
        if not on_grid.repaired:
            log.warning(
                "line %s: no millisecond schedule keeps every timing rule; times rounded to the nearest millisecond",
                ln.code,
            )
        k = HISTORY  # the decision is local service 2
        decision.append(
            {
                "line": ln.code,
                "trip": trip_ids(ln.code, first + HISTORY),
                "departure": round_times(on_grid.departure[:, k]),
                "departure_iso": iso_times(network, day, on_grid.departure[:, k]),
                "arrival": round_times(on_grid.arrival[:, k]),
                "running": round_times(on_grid.running[:, k]),
                "units": int(dec.units[m]),
                "trip_units": units[:, HISTORY].tolist(),
            }
        )
        schedule.append(
            {
                "line": ln.code,
                "first_service": first.tolist(),
                "trip": trip_ids(ln.code, first[:, None] + np.arange(N)[None, :]),
                "departure": round_times(on_grid.departure),
                "arrival": round_times(on_grid.arrival),
                "departure_iso": iso_times(network, day, on_grid.departure),
                "arrival_iso": iso_times(network, day, on_grid.arrival),
                "units": units.tolist(),
                "free_units": np.asarray(cr.result.integers.units[m]).astype(int).tolist(),
                "order": np.asarray(cr.result.integers.order[m]).astype(int).tolist(),
            }
        )
    body["decision"] = {"lines": decision}
    body["schedule"] = {"lines": schedule}
    return body
