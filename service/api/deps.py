"""Named dependencies of the routes (``Annotated`` aliases): the runtime, settings, and the API key check."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Request

from service.api.problems import ProblemError
from service.api.runtime import Runtime
from service.settings import Settings


def get_runtime(request: Request) -> Runtime:
    return request.app.state.runtime


def get_settings(request: Request) -> Settings:
    return request.app.state.runtime.settings


RuntimeDep = Annotated[Runtime, Depends(get_runtime)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


def _given_key(request: Request) -> str | None:
    key = request.headers.get("x-api-key")
    if key is None:
        auth = request.headers.get("authorization", "")
        if auth[:7].lower() == "bearer ":
            key = auth[7:].strip()
    return key


def _check(request: Request, settings: Settings) -> None:
    if settings.api_key is None:
        return
    given = _given_key(request)
    expected = settings.api_key.get_secret_value().encode()
    # compare_digest on bytes of possibly different length still takes time independent of where they differ
    if given is None or not hmac.compare_digest(given.encode("utf-8", "replace"), expected):
        raise ProblemError(401, "unauthorized", "API key missing or wrong",
                           "send the key in the X-API-Key header (or Authorization: Bearer <key>)", "unauthorized",
                           {"WWW-Authenticate": 'Bearer realm="resched"'})


def require_key(request: Request, settings: SettingsDep) -> None:
    """Writes: the API key when one is configured."""
    _check(request, settings)


def require_key_for_reads(request: Request, settings: SettingsDep) -> None:
    """Reads: the API key when one is configured, unless ``protect_reads`` is turned off. Stored schedules are
    operational data; /healthz, /readyz and /metrics do not use this (probes and scrapers carry no key)."""
    if settings.protect_reads:
        _check(request, settings)


WriteAuth = Depends(require_key)
ReadAuth = Depends(require_key_for_reads)
