"""Prometheus metrics of the service. The names are a contract with the dashboards (deploy/): do not rename.

All metrics live in one registry, :data:`REGISTRY`, served by ``GET /metrics``, with the process collector
(CPU, memory, file descriptors of this process) and the platform collector (Python version). One uvicorn
worker per process is assumed (scale with processes or pods, each scraped on its own); see docs/service.md.
Counters export no ``_created`` series (``disable_created_metrics``): they doubled the series count and no
query used them. Metrics of a ratio end in ``_ratio`` (Prometheus' naming for a unitless fraction).
"""

from __future__ import annotations

import prometheus_client
from prometheus_client import (
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    PlatformCollector,
    ProcessCollector,
    generate_latest,
)
from prometheus_client.exposition import CONTENT_TYPE_LATEST

prometheus_client.disable_created_metrics()

REGISTRY = CollectorRegistry(auto_describe=True)
ProcessCollector(registry=REGISTRY)
PlatformCollector(registry=REGISTRY)

#: ``outcome`` of POST /reschedule: ok, infeasible and budget_exhausted are answers (200); the rest are refusals.
OUTCOMES = (
    "ok",
    "infeasible",
    "budget_exhausted",
    "invalid",
    "bad_request",
    "unauthorized",
    "conflict",
    "overloaded",
    "too_large",
    "error",
)
STAGES = ("queue", "convert", "validate", "assemble", "reduce", "infer", "solve", "persist", "total")
# 5 and 22 are the default polish cap and control budget, the thresholds of the latency alerts (alerts.yml): an
# answer extended up to POLISH_MAX_S (20 s) and persisted stays in the 22 s bucket.
STAGE_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 15.0, 22.0, 30.0, 60.0, 120.0, 240.0)

requests_total = Counter("resched_requests", "POST /reschedule requests by outcome", ["outcome"], registry=REGISTRY)
stage_seconds = Histogram(
    "resched_stage_seconds",
    "Wall time of one request stage (s); queue: the wait for a solver worker",
    ["stage"],
    buckets=STAGE_BUCKETS,
    registry=REGISTRY,
)
decisions_total = Counter(
    "resched_decisions", "Served decisions by source (network:<rank> or fallback:<rung>)", ["source"], registry=REGISTRY
)
ensemble_attempts = Histogram(
    "resched_ensemble_attempts",
    "Ensemble members tried per request",
    buckets=(0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 30, 64),
    registry=REGISTRY,
)
lp_iterations = Histogram(
    "resched_lp_iterations",
    "Simplex iterations per LP solve",
    buckets=(0, 1, 10, 30, 100, 300, 1000, 3000, 10000, 30000, 100000),
    registry=REGISTRY,
)
in_flight = Gauge("resched_in_flight", "Control calls running on the solver workers", registry=REGISTRY)
queue_depth = Gauge(
    "resched_queue_depth", "Requests waiting in the admission queue for a solver worker", registry=REGISTRY
)
build_info = Gauge(
    "resched_build_info",
    "1, labelled with the package version, source revision and the ensemble version served",
    ["version", "revision", "models"],
    registry=REGISTRY,
)
model_loaded = Gauge("resched_model_loaded", "1 for the ensemble version loaded", ["version"], registry=REGISTRY)
model_reloads_total = Counter(
    "resched_model_reloads", "Model reloads (POST /models/reload, SIGHUP) by result", ["result"], registry=REGISTRY
)
model_reload_failed = Gauge(
    "resched_model_reload_failed",
    "1 while the last reload failed (the previous set is still served)",
    registry=REGISTRY,
)
last_decision_timestamp = Gauge(
    "resched_last_decision_timestamp_seconds", "Unix time of the last feasible decision served", registry=REGISTRY
)
ready = Gauge("resched_ready", "1 when models are loaded and warmed and the database is reachable", registry=REGISTRY)
shadow_gap = Histogram(
    "resched_shadow_gap_ratio",
    "Relative gap of served objectives to the shadow MILP",
    buckets=(0.0, 0.001, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0),
    registry=REGISTRY,
)
shadow_gap_last = Gauge(
    "resched_shadow_gap_last_ratio", "Relative gap of the last shadow-checked decision", registry=REGISTRY
)
retention_deleted_total = Counter(
    "resched_retention_deleted", "Decisions deleted by retention (automatic or resched db prune)", registry=REGISTRY
)

certified_gap = Histogram(
    "resched_certified_gap_ratio",
    "Proven relative gap of each served schedule to the optimum: (objective - bound) / objective",
    buckets=(0.0, 0.0001, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 1.0),
    registry=REGISTRY,
)
out_of_distribution_total = Counter(
    "resched_out_of_distribution",
    "Answers whose reduced state lies outside the "
    "networks' training distribution (quality.in_distribution.verdict = out)",
    registry=REGISTRY,
)
POLISH_OUTCOMES = ("improved", "unchanged", "failed", "skipped")
polish_total = Counter("resched_polish", "MILP polishes of served schedules by outcome", ["outcome"], registry=REGISTRY)
EXTENSION_ENDS = ("target", "closed", "limit")
polish_extended_total = Counter(
    "resched_polish_extended",
    "Polishes that went on past RESCHED_POLISH_S because the "
    "certified gap was above RESCHED_POLISH_TARGET_GAP at the cap, by how they ended: target "
    "(proven), closed (the MILP's own gap) or limit (RESCHED_POLISH_MAX_S or the budget)",
    ["ended"],
    registry=REGISTRY,
)

for _o in POLISH_OUTCOMES:
    polish_total.labels(_o)
for _o in EXTENSION_ENDS:
    polish_extended_total.labels(_o)
for _o in OUTCOMES:  # export zeros so dashboards see every series from the start
    requests_total.labels(_o)
for _s in STAGES:
    stage_seconds.labels(_s)
for _r in ("ok", "failed"):
    model_reloads_total.labels(_r)


def set_build_info(version: str, revision: str, models: str) -> None:
    """One ``resched_build_info`` series: the labels of the set now served (a reload replaces it)."""
    build_info.clear()
    build_info.labels(version, revision, models).set(1)


def set_model_loaded(version: str) -> None:
    model_loaded.clear()
    model_loaded.labels(version).set(1)


def exposition() -> tuple[bytes, str]:
    """The text exposition of :data:`REGISTRY` and its content type."""
    return generate_latest(REGISTRY), CONTENT_TYPE_LATEST
