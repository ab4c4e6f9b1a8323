"""Service settings: every constant an operator may change, read once from ``RESCHED_*`` environment variables.

:func:`load_settings` turns a pydantic validation error into :class:`SettingsError` whose message names the
environment variable and the bad value, so a misconfigured deployment fails at start-up with something useful.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import AliasChoices, Field, SecretStr, ValidationError, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from service.errors import SettingsError

REPO = Path(__file__).resolve().parents[1]
ENV_PREFIX = "RESCHED_"


class Settings(BaseSettings):
    """Settings of the rescheduling service (environment variables ``RESCHED_<NAME>``)."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="ignore", frozen=True)

    # --- where and what
    host: str = Field("127.0.0.1", description="interface uvicorn binds")
    port: int = Field(8000, ge=1, le=65535, description="TCP port uvicorn binds")
    data_dir: Path = Field(Path("data"), description="directory of the default SQLite database")
    database_url: str | None = Field(
        None, validation_alias=AliasChoices("RESCHED_DATABASE_URL", "DATABASE_URL"),
        description="SQLAlchemy URL; default sqlite:///<data_dir>/resched.sqlite (WAL); postgresql+psycopg://... for PostgreSQL")
    models_dir: Path = Field(REPO / "models", description="directory of the bundled ensemble (manifest + weights)")
    case: str = Field("beijing", description="bundled case name or path of a case file")
    horizon: int = Field(40, ge=4, le=200, description="N_p, services per platform in the MPC window")

    # --- the controller
    budget_s: float = Field(10.0, gt=0, le=600, description="wall-time budget of one control call (s)")
    milp_fallback_s: float = Field(5.0, gt=0, le=600, description="time limit of the MILP fallback rung (s), within the budget")
    top_k: int = Field(1, ge=1, le=64, description="ensemble members solved at once in parallel threads (1 = sequential)")
    highs_threads: int = Field(1, ge=1, le=64, description="HiGHS threads per solve")
    torch_threads: int = Field(1, ge=1, le=64, description="torch intra-op threads, set once per process")
    warm_across_requests: bool = Field(True, description="start each request's first LP from the previous request's basis")
    polish_s: float = Field(5.0, ge=0, le=600, description="cap of the MILP polish after a learned plan (s; 0 = off); "
                                                         "the polish also stays within what is left of the budget")
    certify: bool = Field(True, description="bound every answer by the LP relaxation of its MILP (about one warm LP "
                                            "more per request); off with POLISH_S=0, answers carry no bound")
    polish_mip_gap: float = Field(1e-3, gt=0, lt=1, description="the polish stops once it proves this relative gap")
    streams: int = Field(64, ge=1, le=100_000, description="dispatch streams whose warm starts (basis, previous plan) "
                                                           "are kept in memory, least recently used dropped first")
    state_tolerance_s: float = Field(1.0, ge=0, le=600, description="slack of the state's times against the operating "
                                     "rules (dwell, running band, upstream arrival, window) (s)")
    state_tolerance_pax: float = Field(1.0, ge=0, le=10_000, description="slack of the state's passenger counts "
                                       "against capacity x units and the upstream boarding (passengers)")

    # --- the API
    api_key: SecretStr | None = Field(None, description="when set, POST requires it in X-API-Key or Authorization: Bearer")
    protect_reads: bool = Field(False, description="when set with api_key, GET endpoints other than health/metrics need it too")
    max_body_bytes: int = Field(4_000_000, ge=1024, description="request bodies above this size are refused with 413")
    max_concurrency: int = Field(2, ge=1, le=64, description="control calls at once; more get 429 at once")
    migrate_on_startup: bool = Field(True, description="run Alembic migrations to head at start-up")
    warm_delay_s: float = Field(0.0, ge=0, le=600, description="wait before loading models (staged roll-outs, tests)")
    graceful_shutdown_s: float = Field(30.0, ge=0, description="time uvicorn gives in-flight requests on shutdown (s)")

    # --- drift monitor
    shadow_milp: bool = Field(False, description="solve the MILP in the background after each answer and export the gap")
    shadow_time_limit_s: float = Field(60.0, gt=0, le=3600, description="time limit of a shadow MILP (s)")
    shadow_mip_gap: float = Field(1e-3, gt=0, lt=1, description="mip_rel_gap of a shadow MILP")

    @model_validator(mode="after")
    def _budgets(self) -> Settings:
        if self.milp_fallback_s > self.budget_s:
            raise ValueError(f"RESCHED_MILP_FALLBACK_S = {self.milp_fallback_s} exceeds RESCHED_BUDGET_S = {self.budget_s}")
        return self

    @property
    def url(self) -> str:
        """The database URL in effect."""
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'resched.sqlite').as_posix()}"


def load_settings(**overrides) -> Settings:
    """Read the environment (``overrides`` win); raise :class:`SettingsError` naming each bad variable."""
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
            value = err.get("input")
            shown = "" if isinstance(value, dict) else f" {value!r}"
            parts.append(f"{name}: bad value{shown} ({err['msg']})")
        raise SettingsError("; ".join(parts)) from exc
