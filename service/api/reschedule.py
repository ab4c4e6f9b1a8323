"""The POST /reschedule use case: idempotency, state, controller, persistence, metrics. Runs in a worker thread.

Order of work: the request id is looked up (a stored answer is replayed, a different body is a 409); the body
becomes a domain state (422 naming line, field and index); the controller answers; request and decision are
stored in one transaction (the unique request id decides races); only then is the answer returned.
"""

from __future__ import annotations

import logging
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from datetime import date, datetime

from service.api.codec import invalid_state, response_body, to_state
from service.api.problems import ProblemError
from service.api.schemas import RescheduleRequest
from service.control.controller import Controller
from service.control.outcome import NOT_LP, ControlResult, ControlStatus
from service.control.predictor import Verdict
from service.control.streams import DEFAULT_STREAM
from service.errors import StateError, StorageError
from service.mpc.solve import solve_milp
from service.network.case import Network
from service.network.demand import Demand
from service.observability import metrics
from service.storage.repository import NewDecision, Repository, body_hash

log = logging.getLogger("resched")


@dataclass(frozen=True)
class Serving:
    """What one POST /reschedule needs, named: the network and its expected demand, the server's horizon, the
    repository and the controller (and the ensemble size, for the provenance)."""

    network: Network
    expected: Demand
    horizon: int
    repo: Repository
    controller: Controller
    ensemble_size: int


@dataclass(frozen=True)
class ShadowLimits:
    """The shadow MILP's time limit (s), relative gap and HiGHS threads."""

    time_limit_s: float
    mip_gap: float
    threads: int


def _conflict(request_id: str) -> ProblemError:
    return ProblemError(
        409,
        "request-id-conflict",
        "request_id already used with a different body",
        f"request_id {request_id!r} was stored with a different body; use a new id",
        "conflict",
    )


def _replay(stored: dict) -> dict:
    return stored | {"replayed": True}


def handle(
    sv: Serving, req: RescheduleRequest, received_at: datetime, queued: float = 0.0
) -> tuple[dict, ControlResult | None]:
    """The response body of ``req`` (and the control result when computed here, for the shadow check).
    ``queued``: the seconds it waited for a worker (reported in ``timings.queue``).

    Catches only what it answers: a state the validator refuses (422) and a storage failure (503).
    """
    t0 = time.perf_counter()
    body = req.model_dump(mode="json")
    digest = body_hash(body)
    if req.request_id is not None:
        try:
            found = sv.repo.find_request(req.request_id, digest)
        except StorageError as exc:
            raise _storage(exc) from exc
        if found is not None and found.conflict:
            raise _conflict(req.request_id)
        if found is not None and found.response is not None:
            metrics.requests_total.labels(_outcome(found.response)).inc()
            return _replay(found.response), None
    day = req.service_day or sv.network.clock.service_day(received_at)
    state = to_state(sv.network, req, sv.horizon, sv.expected, day)
    t_convert = time.perf_counter() - t0
    try:
        cr = sv.controller.decide(state, stream=req.stream or DEFAULT_STREAM)
    except StateError as exc:  # the validator's violations, named by the request's line index
        raise invalid_state(req, exc) from exc
    timings = {"queue": queued, "convert": t_convert} | cr.timings
    schedule_id = uuid.uuid4().hex
    response = response_body(
        sv.network,
        state,
        cr,
        schedule_id,
        req.request_id,
        day,
        sv.ensemble_size,
        timings | {"persist": None, "total": None},
    )
    t_p = time.perf_counter()
    try:
        stored = sv.repo.save(
            req.request_id,
            received_at,
            digest,
            body,
            NewDecision(
                id=schedule_id,
                s0=state.s0,
                status=cr.status.value,
                source=cr.source,
                objective=cr.objective,
                model_version=cr.model_version,
                provenance=response["provenance"],
                timings=timings,
                response=response,
                stream=cr.stream,
                bound=None if cr.quality is None else cr.quality.bound,
                certified_gap_pct=None if cr.quality is None else cr.quality.certified_gap_pct,
            ),
        )
    except StorageError as exc:
        raise _storage(exc) from exc
    timings["persist"] = time.perf_counter() - t_p
    timings["total"] = time.perf_counter() - t0 + queued
    if stored.conflict:
        raise _conflict(str(req.request_id))  # only a request id can conflict
    if stored.decision_id != schedule_id and stored.response is not None:  # a concurrent duplicate was first
        metrics.requests_total.labels(_outcome(stored.response)).inc()
        return _replay(stored.response), None
    _observe(cr, timings)
    response["timings"] = {k: round(float(v), 6) for k, v in timings.items()}
    return response, cr


def _storage(exc: Exception) -> ProblemError:
    log.error("storage failed: %s", exc)
    return ProblemError(
        503,
        "storage-unavailable",
        "The database is not available",
        "the decision could not be stored and is therefore not served; retry",
        "error",
        {"Retry-After": "1"},
    )


def _outcome(response: dict) -> str:
    """The metrics outcome of a stored answer: its status (ok, infeasible, budget_exhausted)."""
    status = response.get("status")
    return status if status in metrics.OUTCOMES else "error"


def _observe(cr: ControlResult, timings: dict) -> None:
    ok = cr.status == ControlStatus.OK
    metrics.requests_total.labels(cr.status.value).inc()
    if not ok:
        log.warning("no schedule: %s (%s)", cr.status.value, cr.reason)
    for a in cr.attempts:  # a network or solver that raised: answered by the next rung, but worth a look
        if a.status.startswith("error"):
            log.warning("%s failed: %s", a.source, a.status)
    for stage, v in timings.items():
        metrics.stage_seconds.labels(stage).observe(v)
    metrics.ensemble_attempts.observe(cr.networks_tried)
    for a in cr.attempts:
        if a.source not in NOT_LP:
            metrics.lp_iterations.observe(a.iterations)
    if ok:
        metrics.decisions_total.labels(cr.source).inc()
        metrics.last_decision_timestamp.set(time.time())
    if cr.polish is not None:
        metrics.polish_total.labels(cr.polish.outcome.value).inc()
        if cr.polish.extension_end is not None:
            metrics.polish_extended_total.labels(cr.polish.extension_end).inc()
    if cr.quality is not None and cr.quality.certified_gap_pct is not None:
        metrics.certified_gap.observe(cr.quality.certified_gap_pct / 100.0)
    if cr.in_distribution is not None and cr.in_distribution.verdict == Verdict.OUT:
        metrics.out_of_distribution_total.inc()


def shadow_check(
    sv: Serving,
    limits: ShadowLimits,
    schedule_id: str,
    req: RescheduleRequest,
    day: date,
    served: float,
    release: Callable[[], None],
) -> None:
    """Solve the MILP of the same state (time-limited) and store and export the served decision's gap to it;
    ``day`` is the answer's service day (its ISO times' origin); ``release`` frees the shadow slot however it ends."""
    try:
        state = to_state(sv.network, req, sv.horizon, sv.expected, day)
        res = solve_milp(
            sv.network,
            state,
            limits.time_limit_s,
            limits.mip_gap,
            limits.threads,
            tolerances=sv.controller.config.tolerances,
        )
        if res.objective is None:
            sv.repo.set_shadow(schedule_id, None, None)
            return
        gap = (served - res.objective) / max(abs(res.objective), 1e-9)
        sv.repo.set_shadow(schedule_id, res.objective, gap)
        metrics.shadow_gap.observe(max(gap, 0.0))
        metrics.shadow_gap_last.set(gap)
    except Exception as exc:  # noqa: BLE001 - the drift monitor must never affect serving
        log.warning("shadow check of %s failed: %s", schedule_id, exc)
    finally:
        release()
