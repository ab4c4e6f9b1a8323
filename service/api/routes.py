"""The routes: each parses, calls one function and shapes the response."""

from __future__ import annotations

import asyncio
import re
import time
from datetime import date, datetime, timezone
from typing import Annotated

from fastapi import APIRouter, Depends, Header, Query, Request
from fastapi.responses import JSONResponse, Response
from starlette.background import BackgroundTask

from service.api import reschedule as usecase
from service.api.codec import network_body
from service.api.deps import DispatchAuth, OperatorAuth, ReadAuth, RuntimeDep
from service.api.problems import TYPES, ProblemError, responses
from service.api.request_log import note
from service.api.responses import FastJSONResponse
from service.api.runtime import ModelState, Runtime
from service.api.schemas import (
    STREAM_MAX,
    STREAM_PATTERN,
    Health,
    ModelsOut,
    NetworkOut,
    ProblemType,
    Readiness,
    ReloadOut,
    RescheduleRequest,
)
from service.api.strict import StrictJSONRoute
from service.api.svg import diagram
from service.api.version import API_VERSION
from service.api.views import View, render
from service.control.outcome import ControlStatus
from service.errors import Refused, ReloadBusy
from service.observability import metrics

router = APIRouter(route_class=StrictJSONRoute)
ID = re.compile(r"^[0-9a-f]{32}$")
ViewQuery = Annotated[
    View,
    Query(
        description="full (default): the decision and the whole window; decision: only "
        "what to apply now, the provenance and the ids"
    ),
]
InternalsQuery = Annotated[bool, Query(description="add the solver's integers (free_units, order) to the schedule")]
ANSWER = {
    "description": "a schedule (status ok), or none with the reason (status infeasible or budget_exhausted); "
    "the body of the view asked for",
    "content": {
        "application/json": {
            "schema": {
                "anyOf": [
                    {"$ref": "#/components/schemas/RescheduleResponse"},
                    {"$ref": "#/components/schemas/RescheduleDecisionResponse"},
                ]
            }
        }
    },
}


def _not_ready(rt: Runtime) -> ProblemError:
    why = f"models are {rt.state.value}" + (f": {rt.error}" if rt.error else "")
    return ProblemError(
        503, "not-ready", "The service is not ready", why + "; poll GET /readyz", "error", {"Retry-After": "1"}
    )


def _overloaded(exc: Refused) -> ProblemError:
    return ProblemError(
        429,
        "overloaded",
        "Too many requests waiting",
        exc.detail,
        "overloaded",
        {"Retry-After": str(exc.retry_after)},
        reason=exc.reason,
    )


def admit(rt: RuntimeDep) -> None:
    """Refuse at once (before the body is parsed) when the admission queue is full."""
    try:
        rt.admission.check()
    except Refused as exc:
        raise _overloaded(exc) from None


def stream_of(request: Request, req: RescheduleRequest) -> str | None:
    """The dispatch stream a request names (a ``stream`` field, or the ``X-Resched-Stream`` header), if any."""
    return getattr(req, "stream", None) or request.headers.get("x-resched-stream")


@router.post(
    "/reschedule",
    dependencies=[DispatchAuth, Depends(admit)],
    response_model=None,
    tags=["control"],
    operation_id="reschedule",
    response_class=FastJSONResponse,
    responses={200: ANSWER} | responses(401, 403, 409, 413, 422, 429, 503),
)
async def post_reschedule(
    req: RescheduleRequest,
    rt: RuntimeDep,
    request: Request,
    view: ViewQuery = View.FULL,
    internals: InternalsQuery = False,
    x_resched_stream: Annotated[
        str | None,
        Header(
            min_length=1,
            max_length=STREAM_MAX,
            pattern=STREAM_PATTERN,
            description="the dispatch stream, when the body has no stream field (the field wins; "
            "both and different is a 422)",
        ),
    ] = None,
) -> FastJSONResponse:
    """Reschedule the network from this state: the decision to apply now and the whole window.

    Every answer is stored before it is sent (``GET /schedules/{id}``); an answer of 1 KB or more is gzip-compressed
    when the client sends ``Accept-Encoding: gzip``. Waits in the admission queue (FIFO) while every solver worker
    is busy; 429 only when the queue is full or the wait passes ``RESCHED_QUEUE_WAIT_S``.
    """
    note(request, request_id=req.request_id, stream=stream_of(request, req))
    if rt.state != ModelState.READY or rt.registry.current is None:
        raise _not_ready(rt)
    req = with_stream(req, x_resched_stream)
    try:
        waited = await rt.admission.acquire()
    except Refused as exc:
        raise _overloaded(exc) from None
    t = time.perf_counter()
    try:
        loop = asyncio.get_running_loop()
        # Read once, after the wait: a reload swaps it, and this request keeps the set it started on.
        served = rt.registry.current
        assert served is not None  # once ready, a set is always served (a failed reload keeps the old one)
        sv = usecase.Serving(
            rt.network, rt.expected, rt.settings.horizon, rt.repo, served.controller, len(served.predictor)
        )
        body, cr = await loop.run_in_executor(rt.executor, usecase.handle, sv, req, datetime.now(timezone.utc), waited)
    finally:
        rt.admission.release(time.perf_counter() - t)
    note(
        request,
        schedule_id=body.get("schedule_id"),
        source=(body.get("provenance") or {}).get("source"),
        outcome=body.get("status"),
        queue_ms=round(waited * 1000, 1),
        replayed=body.get("replayed", False),
    )
    task = None
    if (
        rt.settings.shadow_milp
        and cr is not None
        and cr.status == ControlStatus.OK
        and rt.shadow_slot.acquire(blocking=False)
    ):

        def submit():
            try:
                limits = usecase.ShadowLimits(
                    rt.settings.shadow_time_limit_s, rt.settings.shadow_mip_gap, rt.settings.highs_threads
                )
                rt.shadow_executor.submit(
                    usecase.shadow_check,
                    sv,
                    limits,
                    body["schedule_id"],
                    req,
                    date.fromisoformat(body["service_day"]),
                    cr.objective,
                    rt.shadow_slot.release,
                )
            except RuntimeError:  # shutting down
                rt.shadow_slot.release()

        task = BackgroundTask(submit)
    return FastJSONResponse(render(body, view, internals), background=task)


def with_stream(req: RescheduleRequest, header: str | None) -> RescheduleRequest:
    """The request with the stream of the X-Resched-Stream header when its body names none: the body field is
    the primary way (it is stored with the request and part of its idempotency digest)."""
    if header is None:
        return req
    if req.stream is None:
        return req.model_copy(update={"stream": header})
    if req.stream != header:
        msg = f"stream {req.stream!r} in the body and {header!r} in X-Resched-Stream differ; send one"
        raise ProblemError(
            422,
            "invalid-request",
            "The request does not match the schema",
            f"stream: {msg}",
            "invalid",
            errors=[{"field": "stream", "message": msg}],
        )
    return req


def _stored(rt: Runtime, schedule_id: str) -> dict:
    body = rt.repo.get_decision(schedule_id) if ID.match(schedule_id) else None
    if body is None:
        raise ProblemError(404, "not-found", "No such schedule", f"no schedule {schedule_id!r}")
    return body


@router.get(
    "/schedules/{schedule_id}",
    dependencies=[ReadAuth],
    response_model=None,
    tags=["control"],
    operation_id="getSchedule",
    response_class=FastJSONResponse,
    responses={200: ANSWER} | responses(401, 403, 404),
)
def get_schedule(
    schedule_id: str, rt: RuntimeDep, view: ViewQuery = View.FULL, internals: InternalsQuery = False
) -> FastJSONResponse:
    """A stored answer, as it was served (timings of persist and total are null in the stored copy)."""
    return FastJSONResponse(render(_stored(rt, schedule_id), view, internals))


@router.get(
    "/schedules/{schedule_id}/diagram.svg",
    dependencies=[ReadAuth],
    tags=["control"],
    operation_id="getScheduleDiagram",
    response_class=Response,
    responses={200: {"content": {"image/svg+xml": {}}, "description": "the diagram"}} | responses(401, 403, 404),
)
def get_diagram(schedule_id: str, rt: RuntimeDep) -> Response:
    """Time-distance diagram of a stored schedule."""
    body = _stored(rt, schedule_id)
    return Response(diagram(rt.network, body), media_type="image/svg+xml")


@router.get(
    "/network",
    dependencies=[ReadAuth],
    tags=["reference"],
    operation_id="getNetwork",
    response_model=NetworkOut,
    responses=responses(401, 403),
)
def get_network(rt: RuntimeDep) -> NetworkOut:
    """The case: lines, stations, platforms, N_p, the clock (time_origin, time_zone) and the array shapes a client
    must send."""
    return network_body(rt.network, rt.settings.horizon)


@router.get(
    "/models",
    dependencies=[ReadAuth],
    tags=["reference"],
    operation_id="getModels",
    response_model=ModelsOut,
    responses=responses(401, 403),
)
def get_models(rt: RuntimeDep) -> ModelsOut:
    """The ensemble: lifecycle state, version, size and manifest. Size 0: every request uses the fallback ladder."""
    ens = rt.ensemble
    return ModelsOut(
        api_version=API_VERSION,
        state=rt.state.value,
        error=rt.public(rt.error),
        version=ens.version,
        size=len(ens),
        empty=len(ens) == 0,
        reason=rt.public(getattr(ens, "reason", None)),
        models_dir=rt.settings.models_dir.name,
        reload=_reload_body(rt),
        manifest=ens.manifest,
    )


def _reload_body(rt: Runtime) -> ReloadOut | None:
    r = rt.registry.last_reload
    if r is None:
        return None
    return ReloadOut(
        result="ok" if r.ok else "failed",
        at=r.at.isoformat(timespec="seconds"),
        version=r.version,
        error=rt.public(r.error),
        seconds=round(r.seconds, 3),
    )


@router.post(
    "/models/reload",
    dependencies=[OperatorAuth],
    tags=["reference"],
    operation_id="reloadModels",
    response_model=ModelsOut,
    responses=responses(401, 403, 409, 422),
)
async def reload_models(rt: RuntimeDep) -> ModelsOut:
    """Load the models directory again, verify and warm the new set, and switch to it atomically. The old set
    keeps serving when the new one fails (422 with the error; also in GET /models and resched_model_reload_failed).
    SIGHUP does the same."""
    try:
        outcome = await asyncio.get_running_loop().run_in_executor(None, rt.reload)
    except ReloadBusy as exc:
        raise ProblemError(409, "reload-in-progress", "A model reload is running", str(exc)) from None
    if not outcome.ok:
        raise ProblemError(
            422,
            "reload-failed",
            "The new model set was not loaded",
            f"{rt.public(outcome.error)}; still serving {rt.ensemble.version}",
            serving=rt.ensemble.version,
        )
    return get_models(rt)


@router.get(
    "/problems/{slug}",
    tags=["reference"],
    operation_id="getProblemType",
    response_model=ProblemType,
    responses=responses(404),
)
def get_problem_type(slug: str) -> ProblemType:
    """What a problem ``type`` (``/problems/<slug>``) means, when it is answered and how it is counted."""
    kind = TYPES.get(slug)
    if kind is None:
        raise ProblemError(
            404, "not-found", "No such problem type", f"no problem type {slug!r}; the types are {sorted(TYPES)}"
        )
    return ProblemType(
        type=f"/problems/{slug}",
        title=kind.title,
        status=kind.status,
        description=kind.description,
        counted_as=kind.counted_as,
    )


@router.get("/healthz", tags=["operations"], operation_id="healthz", response_model=Health, responses=responses())
def healthz() -> Health:
    """The process is alive (says nothing about models or the database)."""
    return Health(api_version=API_VERSION, status="alive")


@router.get(
    "/readyz",
    tags=["operations"],
    operation_id="readyz",
    response_model=Readiness,
    responses={503: {"description": "not ready (the same body, ready false)", "model": Readiness}} | responses(),
)
def readyz(rt: RuntimeDep) -> JSONResponse:
    """Ready: models loaded and warmed by one real solve, and the database reachable."""
    db = rt.db_ok()
    ok = rt.state == ModelState.READY and db
    metrics.ready.set(1 if ok else 0)
    return JSONResponse(
        {
            "api_version": API_VERSION,
            "ready": ok,
            "models": rt.state.value,
            "database": db,
            "error": rt.public(rt.error),
        },
        status_code=200 if ok else 503,
    )


@router.get(
    "/metrics",
    tags=["operations"],
    operation_id="metrics",
    response_class=Response,
    responses={200: {"content": {"text/plain": {}}, "description": "Prometheus text format"}} | responses(),
)
def get_metrics(request: Request) -> Response:
    """Prometheus text exposition."""
    data, ctype = metrics.exposition()
    return Response(data, media_type=ctype)
