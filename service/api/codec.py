"""Conversions at the API edge: request body <-> domain state, control result -> response body.

Pure functions of the network and the values: the only place where the API's names and the core's arrays
meet. :func:`to_state` checks everything the network determines (shapes, ranges, order of times) and raises
one :class:`ProblemError` listing each bad field by line, field and index.
"""

from __future__ import annotations

from datetime import date

import numpy as np

from service.api.problems import ProblemError
from service.api.schemas import NetworkOut, RescheduleRequest
from service.api.version import API_VERSION
from service.control.controller import ControlResult
from service.errors import StateError
from service.mpc.state import HISTORY, Decision, Integers, LineState, MpcState, validate_state
from service.network.case import Network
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


def network_body(network: Network, horizon: int) -> NetworkOut:
    """The ``GET /network`` body: what a client needs to build requests and read answers."""
    N, ops, tt = horizon, network.operations, network.timetable
    lines = []
    for ln in network.lines:
        P = ln.platforms
        lines.append({
            "code": ln.code, "name": ln.name,
            "stations": [{"code": c, "name": n} for c, n in zip(ln.station_codes, ln.station_names)],
            "platforms": P, "platform_labels": [ln.platform_label(p) for p in range(P)],
            "has_demand": ln.has_demand.tolist(), "depot_station": ln.depot_station,
            "return_lag": list(ln.return_lag),
            "shapes": {f: [P, HISTORY] for f in PAIRS} | {"waiting": [P], "rates": [P, N + 1], "depot": []},
        })
    return NetworkOut.model_validate({
        "api_version": API_VERSION, "name": network.name, "digest": network.digest, "horizon": N, "history": HISTORY,
        "time_origin": tt.time_origin, "time_zone": tt.time_zone, "lines": lines,
        "timetable": {"interval_s": tt.interval, "first_departure_s": tt.first_departure,
                      "planned_dwell_s": tt.planned_dwell, "services": tt.services, "time_origin": tt.time_origin,
                      "time_zone": tt.time_zone},
        "units_range": [ops.units_min, ops.units_max], "baseline_units": ops.baseline_units,
        "transfers": [{"line": network.lines[t.line].code, "platform": t.platform,
                       "from_line": network.lines[t.src_line].code, "from_platform": t.src_platform}
                      for t in network.transfers]})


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

TIME_DECIMALS = 8  # times and durations in answers are rounded to 1e-8 s (see round_times)


def round_times(a) -> list:
    """Seconds rounded to ``TIME_DECIMALS`` (10 ns) as nested lists: the LP's noise (``8639.999999999``) goes.

    Not coarser: the next state's LP takes the applied times as fixed history, and rows that the previous LP left
    tight stay tight, so a perturbation above HiGHS's feasibility tolerance (1e-7) makes it infeasible. Rounding
    the decision to 1e-6 s did that to the second Beijing state of ``tests/integration``; 1e-8 s is a tenth of
    the tolerance. A dispatch system that applies whole seconds needs slack in the model (docs/service.md).
    """
    return np.round(np.asarray(a, float), TIME_DECIMALS).tolist()


def iso_times(network: Network, day: date, seconds: np.ndarray) -> list:
    """ISO 8601 local times (to the second, with UTC offset) of ``seconds`` from the time origin on ``day``."""
    return network.clock.iso(day, seconds)


def trip_ids(code: str, services: np.ndarray) -> list:
    """Trip ids ``<line>-<global service, 4 digits>`` (``LC-0123``) of an array of global service indices.

    The global service index is the same physical run on every platform it serves and does not depend on the
    window, so the id names one train's trip across requests and platforms.
    """
    j = np.asarray(services, dtype=np.int64)
    return np.char.add(f"{code}-", np.char.zfill(j.astype(str), 4)).tolist()


def response_body(network: Network, state: MpcState, cr: ControlResult, schedule_id: str, request_id: str | None,
                  day: date, ensemble_size: int, timings: dict) -> dict:
    """The stored answer of a control result (``timings`` in s per stage): the full view with the solver's
    integers (``free_units``, ``order``), from which :mod:`service.api.views` renders what a client asked for."""
    state_time = float(max(np.asarray(ls.departure).max() for ls in state.lines))
    attempts = [{"source": a.source, "status": a.status, "time_s": round(a.time, 6), "iterations": a.iterations,
                 "objective": a.objective} for a in cr.attempts]
    body = {
        "api_version": API_VERSION, "schedule_id": schedule_id, "request_id": request_id,
        "status": cr.outcome.value, "reason": cr.reason, "s0": state.s0, "horizon": state.horizon,
        "state_time": round(state_time, TIME_DECIMALS), "state_time_iso": iso_times(network, day, np.array([state_time]))[0],
        "service_day": day.isoformat(), "time_zone": network.timetable.time_zone,
        "objective": cr.objective, "model_version": cr.model_version,
        "provenance": {"source": cr.source, "rank": cr.rank, "networks_tried": cr.networks_tried,
                       "ensemble_size": ensemble_size, "attempts": attempts, "model_version": cr.model_version},
        "timings": {k: None if v is None else round(float(v), 6) for k, v in timings.items()},
        "decision": None, "schedule": None, "replayed": False,
    }
    if cr.result is None or cr.result.lines is None:
        return body
    dec = cr.decision()
    decision, schedule = [], []
    for m, (ln, sch) in enumerate(zip(network.lines, cr.result.lines)):
        first = np.asarray(sch.first).astype(np.int64)  # [P] global service of local 0
        N = np.asarray(sch.departure).shape[1]
        units = np.asarray(sch.units).astype(int)
        decision.append({
            "line": ln.code, "trip": trip_ids(ln.code, first + HISTORY),
            "departure": round_times(dec.departure[m]), "departure_iso": iso_times(network, day, dec.departure[m]),
            "arrival": round_times(dec.arrival[m]), "running": round_times(dec.running[m]),
            "units": int(dec.units[m]), "trip_units": units[:, HISTORY].tolist()})
        schedule.append({
            "line": ln.code, "first_service": first.tolist(),
            "trip": trip_ids(ln.code, first[:, None] + np.arange(N)[None, :]),
            "departure": round_times(sch.departure), "arrival": round_times(sch.arrival),
            "departure_iso": iso_times(network, day, sch.departure), "arrival_iso": iso_times(network, day, sch.arrival),
            "units": units.tolist(),
            "free_units": np.asarray(cr.result.integers.units[m]).astype(int).tolist(),
            "order": np.asarray(cr.result.integers.order[m]).astype(int).tolist()})
    body["decision"] = {"lines": decision}
    body["schedule"] = {"lines": schedule}
    return body
