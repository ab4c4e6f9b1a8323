"""Conversions at the API edge: request body <-> domain state, control result -> response body.

Pure functions of the network and the values: the only place where the API's names and the core's arrays
meet. :func:`to_state` checks everything the network determines (shapes, ranges, order of times) and raises
one :class:`ProblemError` listing each bad field by line, field and index.
"""

from __future__ import annotations

from datetime import date

import numpy as np

from service.api.problems import ProblemError
from service.api.schemas import RescheduleRequest
from service.api.version import API_VERSION
from service.control.controller import ControlResult
from service.errors import StateError
from service.mpc.state import HISTORY, Decision, Integers, LineState, MpcState, validate_state
from service.network.case import Network, _parse_hhmm
from service.network.demand import Demand

PAIRS = ("departure", "arrival", "running", "units", "boarded", "arrived", "transferred", "planned_arrival")
MAX_ERRORS = 50


def invalid_state(errors: list[dict]) -> ProblemError:
    first = errors[0]
    detail = f"{first['field']}: {first['message']}" + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else "")
    return ProblemError(422, "invalid-state", "The state does not fit the network", detail, "invalid",
                        errors=errors[:MAX_ERRORS])


def _err(code: str | None, m: int | None, name: str, index: list[int], message: str) -> dict:
    where = "" if m is None else f"lines[{m}] ({code})."
    idx = "".join(f"[{i}]" for i in index)
    return {"field": f"{where}{name}{idx}", "line": code, "name": name, "index": index, "message": message}


def to_state(network: Network, req: RescheduleRequest, horizon: int, expected: Demand) -> MpcState:
    """The domain state of a request (lines put in network order); :class:`ProblemError` 422 when it does not fit."""
    errors: list[dict] = []
    N = horizon
    if req.horizon is not None and req.horizon != horizon:
        errors.append(_err(None, None, "horizon", [], f"bad value {req.horizon} (this server runs N = {horizon})"))
    J = network.timetable.services
    if req.s0 > J:
        errors.append(_err(None, None, "s0", [], f"bad value {req.s0} (the day has {J} services)"))
    codes = [ln.code for ln in network.lines]
    given: dict[str, int] = {}
    for i, ls in enumerate(req.lines):
        if ls.line not in codes:
            errors.append(_err(ls.line, i, "line", [], f"unknown line {ls.line!r}; the network has {codes}"))
        elif ls.line in given:
            errors.append(_err(ls.line, i, "line", [], f"line {ls.line!r} given twice (also lines[{given[ls.line]}])"))
        else:
            given[ls.line] = i
    for c in codes:
        if c not in given and not any(e["name"] == "line" for e in errors):
            errors.append(_err(c, None, "lines", [], f"line {c!r} missing; the network has {codes}"))
    if errors:
        raise invalid_state(errors)

    ops = network.operations
    lines = []
    for ln in network.lines:
        i = given[ln.code]
        ls = req.lines[i]
        P = ln.platforms
        e = lambda name, index, msg: errors.append(_err(ln.code, i, name, index, msg))  # noqa: E731
        arr = {}
        for f in PAIRS:
            v = getattr(ls, f)
            if len(v) != P:
                e(f, [], f"{len(v)} rows, expected {P} (platforms x 2 history services)")
            else:
                arr[f] = np.asarray(v, dtype=int if f == "units" else float).reshape(P, HISTORY)
        if len(ls.waiting) != P:
            e("waiting", [], f"{len(ls.waiting)} values, expected {P} (one per platform)")
        rates = None
        if ls.rates is None:
            first = network.window_start(ln.index, req.s0)
            rates = expected.window(ln.index, first, N + 1)
        elif len(ls.rates) != P or any(len(r) != N + 1 for r in ls.rates):
            bad = next((p for p, r in enumerate(ls.rates) if len(r) != N + 1), None)
            e("rates", [] if bad is None else [bad],
              f"shape expected [{P}, {N + 1}] (platforms x services k = 0..N), got {len(ls.rates)} rows"
              + ("" if bad is None else f", row {bad} has {len(ls.rates[bad])}"))
        else:
            rates = np.asarray(ls.rates, dtype=float)
        if len(arr) == len(PAIRS):
            u = arr["units"]
            for p, h in np.argwhere((u[: P - 1] < ops.units_min) | (u[: P - 1] > ops.units_max))[:5]:
                e("units", [int(p), int(h)], f"bad value {u[p, h]} (expected {ops.units_min}..{ops.units_max} units)")
            d, a, pa = arr["departure"], arr["arrival"], arr["planned_arrival"]
            for p in np.flatnonzero(d[:, 1] <= d[:, 0])[:5]:
                e("departure", [int(p)], f"history departures {d[p].tolist()} are not increasing")
            for p, h in np.argwhere(a > d + 1e-6)[:5]:
                e("arrival", [int(p), int(h)], f"arrival {a[p, h]} is after the departure {d[p, h]}")
            for p in np.flatnonzero(pa[:, 1] <= pa[:, 0])[:5]:
                e("planned_arrival", [int(p)], f"planned arrivals {pa[p].tolist()} are not increasing")
        if errors:
            continue
        lines.append(LineState(
            departure=arr["departure"], arrival=arr["arrival"], running=arr["running"], units=arr["units"],
            boarded=arr["boarded"], arrived=arr["arrived"], transferred=arr["transferred"],
            waiting=np.asarray(ls.waiting, dtype=float), planned_arrival=arr["planned_arrival"],
            depot=int(ls.depot), rates=rates))
    if errors:
        raise invalid_state(errors)
    state = MpcState(int(req.s0), int(N), tuple(lines))
    try:
        validate_state(network, state)
    except StateError as exc:  # a check the core has and this module lacks: still a 422 naming the field
        raise invalid_state([{"field": str(exc).split(":")[0], "line": None, "name": None, "index": [],
                              "message": str(exc)}]) from exc
    return state


def state_to_body(network: Network, state: MpcState, request_id: str | None = None, rates: bool = True,
                  service_day: date | None = None) -> dict:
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


def integers_from_body(network: Network, body: dict) -> Integers:
    """The integer decisions of a response body's schedule (lines in network order)."""
    by = {d["line"]: d for d in body["schedule"]["lines"]}
    lines = [by[ln.code] for ln in network.lines]
    return Integers(units=tuple(np.asarray(d["free_units"], int) for d in lines),
                    order=tuple(np.asarray(d["order"], int).reshape(len(d["free_units"]), -1) for d in lines))


def decision_from_body(network: Network, body: dict) -> Decision:
    """The :class:`Decision` of a response body (lines in network order)."""
    by = {d["line"]: d for d in body["decision"]["lines"]}
    lines = [by[ln.code] for ln in network.lines]
    return Decision(
        departure=tuple(np.asarray(d["departure"], float) for d in lines),
        arrival=tuple(np.asarray(d["arrival"], float) for d in lines),
        running=tuple(np.asarray(d["running"], float) for d in lines),
        units=tuple(int(d["units"]) for d in lines))


# ------------------------------------------------------------------------------------------------ responses


def iso_times(network: Network, day: date, seconds: np.ndarray) -> list:
    """Local ISO 8601 times (to the second) of ``seconds`` from the case's time origin on ``day``."""
    origin = _parse_hhmm(network.timetable.time_origin, "timetable.time_origin")
    base = np.datetime64(day.isoformat(), "s") + np.timedelta64(origin, "s")
    t = base + np.rint(np.asarray(seconds, float)).astype("timedelta64[s]")
    return np.datetime_as_string(t, unit="s").tolist()


def _r(a: np.ndarray) -> list:
    """Full float precision: a client applying rounded times could break a headway by the rounding."""
    return np.asarray(a, float).tolist()


def quality_body(cr: ControlResult) -> dict | None:
    q = cr.quality
    if q is None:
        return None
    return {"objective": q.objective, "bound": q.bound, "certified_gap_pct": q.certified_gap_pct,
            "bound_source": None if q.bound_source is None else q.bound_source.value}


def polish_body(cr: ControlResult) -> dict | None:
    p = cr.polish
    if p is None:
        return None
    return {"outcome": p.outcome.value, "time_s": round(p.time_s, 6), "improvement": p.improvement,
            "improvement_pct": p.improvement_pct, "reason": p.reason}


def response_body(network: Network, state: MpcState, cr: ControlResult, schedule_id: str, request_id: str | None,
                  day: date, ensemble_size: int, timings: dict) -> dict:
    """The response body of a control result (``timings`` in s per stage)."""
    state_time = float(max(np.asarray(ls.departure).max() for ls in state.lines))
    attempts = [{"source": a.source, "status": a.status, "time_s": round(a.time, 6), "iterations": a.iterations,
                 "objective": a.objective} for a in cr.attempts]
    body = {
        "api_version": API_VERSION, "schedule_id": schedule_id, "request_id": request_id,
        "status": cr.outcome.value, "reason": cr.reason, "s0": state.s0, "horizon": state.horizon,
        "state_time": state_time, "state_time_iso": iso_times(network, day, np.array([state_time]))[0],
        "service_day": day.isoformat(), "objective": cr.objective, "model_version": cr.model_version,
        "stream": cr.stream, "quality": quality_body(cr),
        "provenance": {"source": cr.source, "rank": cr.rank, "networks_tried": cr.networks_tried,
                       "ensemble_size": ensemble_size, "attempts": attempts, "model_version": cr.model_version,
                       "polish": polish_body(cr)},
        "timings": {k: None if v is None else round(float(v), 6) for k, v in timings.items()},
        "decision": None, "schedule": None, "replayed": False,
    }
    if cr.result is None or cr.result.lines is None:
        return body
    dec = cr.decision()
    body["decision"] = {"lines": [
        {"line": ln.code, "departure": _r(dec.departure[m]), "departure_iso": iso_times(network, day, dec.departure[m]),
         "arrival": _r(dec.arrival[m]), "running": _r(dec.running[m]), "units": int(dec.units[m])}
        for m, ln in enumerate(network.lines)]}
    body["schedule"] = {"lines": [
        {"line": ln.code, "first_service": np.asarray(sch.first).astype(int).tolist(),
         "departure": _r(sch.departure), "arrival": _r(sch.arrival),
         "departure_iso": iso_times(network, day, sch.departure), "arrival_iso": iso_times(network, day, sch.arrival),
         "units": np.asarray(sch.units).astype(int).tolist(),
         "free_units": np.asarray(cr.result.integers.units[m]).astype(int).tolist(),
         "order": np.asarray(cr.result.integers.order[m]).astype(int).tolist()}
        for m, (ln, sch) in enumerate(zip(network.lines, cr.result.lines))]}
    return body
