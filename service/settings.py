"""Service settings: every constant an operator may change, read once from ``RESCHED_*`` environment variables.

:func:`load_settings` turns a pydantic validation error into :class:`SettingsError` whose message names the
environment variable and the bad value, so a misconfigured deployment fails at start-up with something useful.
It is strict: a ``RESCHED_*`` variable that is no setting (a typo such as ``RESCHED_BUGDET_S``) stops start-up
with the closest valid name, instead of being silently ignored.
"""

from __future__ import annotations

import difflib
import hashlib
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Literal

from pydantic import (
    AliasChoices,
    BaseModel,
    ConfigDict,
    Field,
    SecretStr,
    StringConstraints,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from service.errors import SettingsError
from service.mpc.validation import Tolerances

REPO = Path(__file__).resolve().parents[1]
ENV_PREFIX = "RESCHED_"
#: ``RESCHED_*`` names that are not settings of the service: docker-compose's (image, published address), the
#: PostgreSQL binaries of the test server, and anything under ``RESCHED_TEST_`` (test harness).
NOT_SETTINGS = frozenset({"RESCHED_IMAGE", "RESCHED_PUBLISH", "RESCHED_PG_BINDIR"})
NOT_SETTINGS_PREFIX = "RESCHED_TEST_"
#: The API key of .env.example: a deployment that copied the example without replacing it must not start.
API_KEY_PLACEHOLDER = "change-me"
API_KEY_MIN_LENGTH = 16
#: What a key may do: ``dispatch`` POST /reschedule, ``operator`` model reload and maintenance, ``reader`` GETs
#: and feeds. The single ``RESCHED_API_KEY`` has them all.
Role = Literal["dispatch", "operator", "reader"]
ROLES: tuple[Role, ...] = ("dispatch", "operator", "reader")
#: The key id under which ``RESCHED_API_KEY`` appears in the request log (reserved in ``RESCHED_API_KEYS``).
SINGLE_KEY_ID = "RESCHED_API_KEY"
KEY_ID_PATTERN = r"^[A-Za-z0-9._:\-]{1,64}$"


def _strength(key: str) -> str:
    """``key`` when it is no placeholder and long enough; else :class:`SettingsError` saying how to make one."""
    if key == API_KEY_PLACEHOLDER:
        raise SettingsError(
            f"the placeholder {API_KEY_PLACEHOLDER!r} of .env.example; generate a key, e.g. "
            "python -c 'import secrets; print(secrets.token_urlsafe(32))'"
        )
    if len(key) < API_KEY_MIN_LENGTH:
        raise SettingsError(
            f"{len(key)} characters, at least {API_KEY_MIN_LENGTH} needed; generate one, e.g. "
            "python -c 'import secrets; print(secrets.token_urlsafe(32))'"
        )
    return key


class ApiKeySpec(BaseModel):
    """One entry of ``RESCHED_API_KEYS``: the roles of a key and the key itself or its sha256 (hex).

    The hash form keeps the key out of the deployment's configuration: ``sha256`` is
    ``hashlib.sha256(key.encode()).hexdigest()`` of the key the client sends.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    roles: tuple[Role, ...] = Field(min_length=1, description="dispatch, operator and/or reader")
    key: SecretStr | None = Field(None, description=f"the key itself (at least {API_KEY_MIN_LENGTH} characters)")
    sha256: str | None = Field(None, pattern=r"^[0-9a-f]{64}$", description="lower-case hex sha256 of the key")

    @field_validator("key")
    @classmethod
    def _strong(cls, v: SecretStr | None) -> SecretStr | None:
        return v if v is None else SecretStr(_strength(v.get_secret_value()))

    @model_validator(mode="after")
    def _one_form(self) -> ApiKeySpec:
        if (self.key is None) == (self.sha256 is None):
            raise SettingsError("give exactly one of key and sha256")
        return self

    @property
    def digest(self) -> str:
        """The sha256 (hex) the client's key must hash to."""
        if self.sha256 is not None:
            return self.sha256
        assert self.key is not None  # one of the two, by _one_form
        return key_digest(self.key.get_secret_value())


def key_digest(key: str) -> str:
    """The sha256 (hex) of a key as ``RESCHED_API_KEYS`` stores it."""
    return hashlib.sha256(key.encode("utf-8", "replace")).hexdigest()


class Settings(BaseSettings):
    """Settings of the rescheduling service (environment variables ``RESCHED_<NAME>``)."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="ignore", frozen=True)

    # --- where and what
    host: str = Field("127.0.0.1", description="interface uvicorn binds")
    port: int = Field(8000, ge=1, le=65535, description="TCP port uvicorn binds")
    data_dir: Path = Field(Path("data"), description="directory of the default SQLite database")
    database_url: str | None = Field(
        None,
        validation_alias=AliasChoices("RESCHED_DATABASE_URL", "DATABASE_URL"),
        description="SQLAlchemy URL; default sqlite:///<data_dir>/resched.sqlite (WAL); postgresql+psycopg://... for PostgreSQL",
    )
    sqlite_synchronous: Literal["full", "normal"] = Field(
        "full", description="SQLite PRAGMA synchronous (WAL): full survives power loss, normal only a process crash"
    )
    retention_days: float | None = Field(
        None,
        gt=0,
        description="delete requests and decisions older than this "
        "many days, checked every retention_interval_s; unset keeps everything",
    )
    retention_interval_s: float = Field(3600.0, ge=1, description="period of the automatic retention run (s)")
    models_dir: Path = Field(REPO / "models", description="directory of the bundled ensemble (manifest + weights)")
    case: str = Field("beijing", description="bundled case name or path of a case file")
    horizon: int = Field(40, ge=4, le=200, description="N_p, services per platform in the MPC window")

    # --- the controller
    budget_s: float = Field(
        22.0,
        gt=0,
        le=600,
        description="wall-time budget of one control call (s): POLISH_MAX_S, the polish guard and persisting",
    )
    milp_fallback_s: float = Field(
        5.0, gt=0, le=600, description="time limit of the MILP fallback rung (s), within the budget"
    )
    top_k: int = Field(
        1, ge=1, le=64, description="ensemble members solved at once in parallel threads (1 = sequential)"
    )
    highs_threads: int = Field(1, ge=1, le=64, description="HiGHS threads per solve")
    torch_threads: int = Field(1, ge=1, le=64, description="torch intra-op threads, set once per process")
    warm_across_requests: bool = Field(
        True, description="start each request's first LP from the previous request's basis"
    )
    polish_s: float = Field(
        5.0,
        ge=0,
        le=600,
        description="the MILP polish of a learned plan ends at most this long "
        "after the request arrived (s; 0 = off), within the budget",
    )
    certify: bool = Field(
        True,
        description="bound every answer by the LP relaxation of its MILP (about one warm LP "
        "more per request); off with POLISH_S=0, answers carry no bound",
    )
    polish_mip_gap: float = Field(1e-3, gt=0, lt=1, description="the polish stops once it proves this relative gap")
    polish_target_gap: float = Field(
        0.001,
        gt=0,
        lt=1,
        description="relative certified gap an answer should reach: one whose first plan is certified above "
        "it may take the scan, the descent and the polish past the POLISH_S cap, up to POLISH_MAX_S; with "
        "POLISH_S=0 (and CERTIFY on) it answers with the cheapest of the members' plans instead",
    )
    polish_max_s: float = Field(
        20.0,
        ge=0,
        le=600,
        description="the polish of an answer whose certified gap is above "
        "POLISH_TARGET_GAP at the POLISH_S cap goes on until the target is proven or this long "
        "after the request arrived (s; at most POLISH_S means never), within the budget",
    )
    polish_descent_share: float = Field(
        0.5,
        ge=0,
        le=1,
        description="share of POLISH_S for the descent from the "
        "best member: one train's units or one return at a time (0 = off)",
    )
    polish_scan_share: float = Field(
        0.25,
        ge=0,
        le=1,
        description="share of POLISH_S for LP-checking the other "
        "ensemble members before the polish, which starts from the cheapest (0 = off)",
    )
    own_plans: bool = Field(
        True,
        description="the scan also LP-checks plans that do not depend on the networks: "
        "the fewest units that carry the state's forecast load, one composition per line, "
        "uniform compositions, and the stream's shifted previous plan (first, within the scan share)",
    )
    streams: int = Field(
        64,
        ge=1,
        le=100_000,
        description="dispatch streams whose warm starts (basis, previous plan) "
        "are kept in memory, least recently used dropped first",
    )
    state_tolerance_s: float = Field(
        Tolerances.operating_s,
        ge=0,
        le=600,
        description="slack of the state's times against the operating "
        "rules (dwell, running band, upstream arrival, window) (s)",
    )
    state_tolerance_pax: float = Field(
        Tolerances.pax,
        ge=0,
        le=10_000,
        description="slack of the state's passenger counts "
        "against capacity x units and the upstream boarding (passengers)",
    )

    # --- the API
    api_key: SecretStr | None = Field(
        None,
        description="when set, every endpoint but /healthz, /readyz and /metrics "
        f"requires it in X-API-Key or Authorization: Bearer; at least {API_KEY_MIN_LENGTH} characters",
    )
    api_keys: Annotated[
        dict[Annotated[str, StringConstraints(pattern=KEY_ID_PATTERN)], ApiKeySpec] | None, NoDecode
    ] = Field(
        None,
        description='JSON object of key id -> {"roles": [...], "key": ...} or {"roles": [...], "sha256": ...}; '
        "roles dispatch (POST /reschedule), operator (model reload, maintenance), reader (GETs, feeds); several "
        "keys per role allow rotation; the log names the key id. Works beside api_key, which has every role",
    )
    protect_reads: bool = Field(
        True,
        description="with api_key: GET endpoints need the key too; false opens them "
        "(/healthz, /readyz, /metrics are always open)",
    )
    max_body_bytes: int = Field(4_000_000, ge=1024, description="request bodies above this size are refused with 413")
    max_concurrency: int = Field(
        2, ge=1, le=64, description="solver workers: control calls at once; more wait in the admission queue"
    )
    queue_size: int = Field(
        64, ge=0, le=10_000, description="requests that may wait for a worker (FIFO); one more gets 429 at once"
    )
    queue_wait_s: float = Field(
        90.0,
        gt=0,
        le=3600,
        description="longest wait in the queue (s); then 429. Three calls at the budget fit in it",
    )
    migrate_on_startup: bool = Field(True, description="run Alembic migrations to head at start-up")
    warm_delay_s: float = Field(0.0, ge=0, le=600, description="wait before loading models (staged roll-outs, tests)")
    graceful_shutdown_s: float = Field(30.0, ge=0, description="time uvicorn gives in-flight requests on shutdown (s)")

    # --- logs and build
    log_format: Literal["text", "json"] = Field("text", description="log lines as text or one JSON object per line")
    log_level: Literal["debug", "info", "warning", "error"] = Field("info", description="level of the service's logs")
    revision: str | None = Field(
        None,
        description="source revision in resched_build_info (the image sets it from "
        "a build argument); default: git rev-parse HEAD of the checkout, else unknown",
    )

    # --- drift monitor
    shadow_milp: bool = Field(
        False, description="solve the MILP in the background after each answer and export the gap"
    )
    shadow_time_limit_s: float = Field(60.0, gt=0, le=3600, description="time limit of a shadow MILP (s)")
    shadow_mip_gap: float = Field(1e-3, gt=0, lt=1, description="mip_rel_gap of a shadow MILP")

    @field_validator("api_key")
    @classmethod
    def _strong_key(cls, v: SecretStr | None) -> SecretStr | None:
        return v if v is None else SecretStr(_strength(v.get_secret_value()))

    @field_validator("api_keys", mode="before")
    @classmethod
    def _keys_json(cls, v: object) -> object:
        """The environment gives JSON text; empty (docker-compose's unset default) means no keys."""
        if not isinstance(v, str):
            return v
        if not v.strip():
            return None
        try:
            return json.loads(v)
        except json.JSONDecodeError as exc:
            raise SettingsError(f"not a JSON object ({exc.msg} at character {exc.pos})") from None

    @model_validator(mode="after")
    def _distinct_keys(self) -> Settings:
        keys = dict(self.api_keys or {})
        if SINGLE_KEY_ID in keys:
            raise SettingsError(f"RESCHED_API_KEYS: the key id {SINGLE_KEY_ID!r} is reserved for RESCHED_API_KEY")
        seen: dict[str, str] = {}
        if self.api_key is not None:
            seen[key_digest(self.api_key.get_secret_value())] = SINGLE_KEY_ID
        for key_id, spec in keys.items():
            other = seen.setdefault(spec.digest, key_id)
            if other != key_id:
                raise SettingsError(
                    f"RESCHED_API_KEYS: {key_id!r} has the same key as {other!r}; give each key "
                    "one id with all its roles"
                )
        return self

    @model_validator(mode="after")
    def _budgets(self) -> Settings:
        if self.milp_fallback_s > self.budget_s:
            raise SettingsError(
                f"RESCHED_MILP_FALLBACK_S = {self.milp_fallback_s} exceeds RESCHED_BUDGET_S = {self.budget_s}"
            )
        return self

    @property
    def url(self) -> str:
        """The database URL in effect."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'resched.sqlite').as_posix()}"


def env_names() -> frozenset[str]:
    """Every environment variable a setting reads (``RESCHED_<FIELD>`` and the aliases)."""
    names = {ENV_PREFIX + name.upper() for name in Settings.model_fields}
    for f in Settings.model_fields.values():
        if isinstance(f.validation_alias, AliasChoices):
            names |= {str(c).upper() for c in f.validation_alias.choices}
    return frozenset(names)


def unknown_variables(environ: Mapping[str, str]) -> list[str]:
    """``RESCHED_*`` names of ``environ`` that are no setting, each with the closest valid one when there is one."""
    valid = sorted(n for n in env_names() if n.startswith(ENV_PREFIX))
    out = []
    for name in sorted(environ):
        upper = name.upper()
        if (
            not upper.startswith(ENV_PREFIX)
            or upper in valid
            or upper in NOT_SETTINGS
            or upper.startswith(NOT_SETTINGS_PREFIX)
        ):
            continue
        close = difflib.get_close_matches(upper, valid, n=1, cutoff=0.6)
        out.append(
            f"{name}: not a setting" + (f"; did you mean {close[0]}?" if close else " (see docs/service.md, Settings)")
        )
    return out


def load_settings(**overrides) -> Settings:
    """Read the environment (``overrides`` win); raise :class:`SettingsError` naming each bad or unknown variable."""
    unknown = unknown_variables(os.environ)
    if unknown:
        raise SettingsError("; ".join(unknown))
    try:
        return Settings(**overrides)
    except ValidationError as exc:
        parts = []
        for err in exc.errors():
            loc = [str(x) for x in err.get("loc", ())]
            if not loc:  # a rule across settings: its message names the variables
                parts.append(str(err["msg"]).removeprefix("Value error, "))
                continue
            name = (ENV_PREFIX + loc[0]).upper()
            if loc[0].upper() in ("RESCHED_DATABASE_URL", "DATABASE_URL"):
                name = loc[0].upper()
            if len(loc) > 1:  # inside a structured setting: RESCHED_API_KEYS.dispatch-1.sha256
                name += "." + ".".join(loc[1:])
            value = err.get("input")
            secret = loc[-1] in ("key", "api_key")  # a weak key is still a key: never echoed
            shown = "" if isinstance(value, (dict, list)) or secret else f" {value!r}"
            parts.append(f"{name}: bad value{shown} ({err['msg']})")
        raise SettingsError("; ".join(parts)) from exc
