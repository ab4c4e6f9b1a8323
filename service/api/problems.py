"""Problem details (RFC 9457): every error the API returns is ``application/problem+json`` with a stable ``type``.

    type (stable, relative URI)      status  outcome       when
    /problems/invalid-request        422     invalid       the body is not JSON or does not match the schema
    /problems/invalid-state          422     invalid       the state does not fit the network (shape, sign, order)
    /problems/unauthorized           401     unauthorized  API key missing or wrong
    /problems/request-id-conflict    409     conflict      a request_id reused with a different body
    /problems/overloaded             429     overloaded    more control calls in flight than the concurrency limit
    /problems/too-large              413     too_large     the body exceeds the size limit
    /problems/not-ready              503     error         models not loaded and warmed yet, or the database is down
    /problems/storage-unavailable    503     error         the decision could not be stored (it is not served)
    /problems/not-found              404     -             no such schedule or path
    /problems/method-not-allowed     405     -
    /problems/internal-error         500     error         a bug; the body carries no internals

``outcome`` is the label of ``resched_requests_total`` for POST /reschedule.
"""

from __future__ import annotations

import json
from typing import Any

from fastapi import Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from service.api.version import API_VERSION
from service.errors import ReschedError
from service.observability import metrics

MEDIA_TYPE = "application/problem+json"
RESCHEDULE_PATH = "/reschedule"


class ProblemError(ReschedError):
    """An error answered as a problem document (the API's leaf of :mod:`service.errors`). ``extra`` members are
    added to the body; the use case maps the core's errors (``StateError``, ``StorageError``) to it."""

    def __init__(self, status: int, slug: str, title: str, detail: str, outcome: str | None = None,
                 headers: dict[str, str] | None = None, **extra: Any):
        super().__init__(detail)
        self.status, self.slug, self.title, self.detail = status, slug, title, detail
        self.outcome, self.headers, self.extra = outcome, headers or {}, extra


def problem_body(status: int, slug: str, title: str, detail: str, instance: str | None = None, **extra) -> dict:
    body = {"type": f"/problems/{slug}", "title": title, "status": status, "detail": detail}
    if instance:
        body["instance"] = instance
    return body | extra | {"api_version": API_VERSION}


def problem_response(status: int, slug: str, title: str, detail: str, instance: str | None = None,
                     headers: dict[str, str] | None = None, **extra) -> JSONResponse:
    return JSONResponse(problem_body(status, slug, title, detail, instance, **extra), status_code=status,
                        media_type=MEDIA_TYPE, headers=headers)


def _count(request: Request, outcome: str | None) -> None:
    if outcome and request.method == "POST" and request.url.path == RESCHEDULE_PATH:
        metrics.requests_total.labels(outcome).inc()


def _loc(loc: tuple, body: Any) -> str:
    """``("body", "lines", 0, "units", 3, 1)`` -> ``lines[0] (T1).units[3][1]``, naming the line code."""
    parts = [x for x in loc if x != "body"]
    out = ""
    for i, x in enumerate(parts):
        if isinstance(x, int):
            out += f"[{x}]"
            if i == 1 and parts[0] == "lines" and isinstance(body, dict):
                lines = body.get("lines")
                if isinstance(lines, list) and 0 <= x < len(lines) and isinstance(lines[x], dict):
                    code = lines[x].get("line")
                    if isinstance(code, str):
                        out += f" ({code[:32]})"
        else:
            out += ("." if out else "") + str(x)
    return out or "body"


async def _problem(request: Request, exc: ProblemError) -> JSONResponse:
    _count(request, exc.outcome)
    return problem_response(exc.status, exc.slug, exc.title, exc.detail, request.url.path, exc.headers, **exc.extra)


async def _validation(request: Request, exc: RequestValidationError) -> JSONResponse:
    _count(request, "invalid")
    errors = []
    for e in exc.errors():
        loc = tuple(e.get("loc", ()))
        entry = {"field": _loc(loc, getattr(exc, "body", None)), "message": e.get("msg", "")}
        idx = [x for x in loc[3:] if isinstance(x, int)] if len(loc) > 2 and loc[1:2] == ("lines",) else []
        if len(loc) > 3 and loc[1] == "lines":
            entry |= {"line_index": loc[2] if isinstance(loc[2], int) else None, "name": loc[3], "index": idx}
        errors.append(entry)
    first = errors[0] if errors else {"field": "body", "message": "invalid"}
    detail = f"{first['field']}: {first['message']}" + (f" (and {len(errors) - 1} more)" if len(errors) > 1 else "")
    return problem_response(422, "invalid-request", "The request does not match the schema", detail,
                            request.url.path, errors=json.loads(json.dumps(errors[:50], default=str)))


async def _http(request: Request, exc: StarletteHTTPException) -> JSONResponse:
    slug = {404: "not-found", 405: "method-not-allowed"}.get(exc.status_code, f"http-{exc.status_code}")
    return problem_response(exc.status_code, slug, str(exc.detail), str(exc.detail), request.url.path,
                            getattr(exc, "headers", None))


async def _internal(request: Request, exc: Exception) -> JSONResponse:
    _count(request, "error")
    return problem_response(500, "internal-error", "Internal error",
                            "the server failed on this request; it has been logged", request.url.path)


def install(app) -> None:
    app.add_exception_handler(ProblemError, _problem)
    app.add_exception_handler(RequestValidationError, _validation)
    app.add_exception_handler(StarletteHTTPException, _http)
    app.add_exception_handler(Exception, _internal)
