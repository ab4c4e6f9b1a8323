"""Named dependencies of the routes (``Annotated`` aliases): the runtime, settings, and the API key check."""

from __future__ import annotations

import hmac
from typing import Annotated

from fastapi import Depends, Request, Security
from fastapi.security import APIKeyHeader, HTTPAuthorizationCredentials, HTTPBearer

from service.api.problems import ProblemError
from service.api.runtime import Runtime
from service.settings import Settings


def get_runtime(request: Request) -> Runtime:
    return request.app.state.runtime


def get_settings(request: Request) -> Settings:
    return request.app.state.runtime.settings


RuntimeDep = Annotated[Runtime, Depends(get_runtime)]
SettingsDep = Annotated[Settings, Depends(get_settings)]


# The two ways to send the key, declared so that the OpenAPI document lists them as alternative security schemes.
# auto_error=False: the check below decides (a key is needed only when one is configured) and answers 401 itself.
api_key_header = APIKeyHeader(name="X-API-Key", scheme_name="ApiKey", auto_error=False,
                              description="the service's key (RESCHED_API_KEY); required on POST when set, on GET "
                                          "when RESCHED_PROTECT_READS is also set")
bearer = HTTPBearer(scheme_name="Bearer", auto_error=False,
                    description="the same key as `Authorization: Bearer <key>` (used when X-API-Key is absent)")
ApiKey = Annotated[str | None, Security(api_key_header)]
BearerKey = Annotated[HTTPAuthorizationCredentials | None, Security(bearer)]


def _given_key(header: str | None, token: HTTPAuthorizationCredentials | None) -> str | None:
    if header is not None:
        return header
    return token.credentials.strip() if token is not None else None


def _check(settings: Settings, header: str | None, token: HTTPAuthorizationCredentials | None) -> None:
    if settings.api_key is None:
        return
    given = _given_key(header, token)
    expected = settings.api_key.get_secret_value().encode()
    # compare_digest on bytes of possibly different length still takes time independent of where they differ
    if given is None or not hmac.compare_digest(given.encode("utf-8", "replace"), expected):
        raise ProblemError(401, "unauthorized", "API key missing or wrong",
                           "send the key in the X-API-Key header (or Authorization: Bearer <key>)", "unauthorized",
                           {"WWW-Authenticate": 'Bearer realm="resched"'})


def require_key(settings: SettingsDep, header: ApiKey, token: BearerKey) -> None:
    """Writes: the API key when one is configured."""
    _check(settings, header, token)


def require_key_for_reads(settings: SettingsDep, header: ApiKey, token: BearerKey) -> None:
    """Reads: the API key when one is configured, unless ``protect_reads`` is turned off. Stored schedules are
    operational data; /healthz, /readyz and /metrics do not use this (probes and scrapers carry no key)."""
    if settings.protect_reads:
        _check(settings, header, token)


WriteAuth = Depends(require_key)
ReadAuth = Depends(require_key_for_reads)
