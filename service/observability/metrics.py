"""Prometheus metrics of the service. The names are a contract with the dashboards (deploy/): do not rename.

All metrics live in one registry, :data:`REGISTRY`, served by ``GET /metrics``. One uvicorn worker per
process is assumed (scale with processes or pods, each scraped on its own); see docs/service.md.
"""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

REGISTRY = CollectorRegistry(auto_describe=True)

OUTCOMES = ("ok", "infeasible", "invalid", "unauthorized", "conflict", "overloaded", "too_large", "error")
STAGES = ("convert", "validate", "assemble", "reduce", "infer", "solve", "persist", "total")
STAGE_BUCKETS = (0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0, 60.0, 120.0, 240.0)

requests_total = Counter("resched_requests", "POST /reschedule requests by outcome", ["outcome"], registry=REGISTRY)
stage_seconds = Histogram("resched_stage_seconds", "Wall time of one request stage (s)", ["stage"],
                          buckets=STAGE_BUCKETS, registry=REGISTRY)
decisions_total = Counter("resched_decisions", "Served decisions by source (network:<rank> or fallback:<rung>)",
                          ["source"], registry=REGISTRY)
ensemble_attempts = Histogram("resched_ensemble_attempts", "Ensemble members tried per request",
                              buckets=(0, 1, 2, 3, 4, 5, 6, 8, 10, 12, 15, 20, 30, 64), registry=REGISTRY)
lp_iterations = Histogram("resched_lp_iterations", "Simplex iterations per LP solve",
                          buckets=(0, 1, 10, 30, 100, 300, 1000, 3000, 10000, 30000, 100000), registry=REGISTRY)
model_loaded = Gauge("resched_model_loaded", "1 for the ensemble version loaded", ["version"], registry=REGISTRY)
last_decision_timestamp = Gauge("resched_last_decision_timestamp_seconds",
                                "Unix time of the last feasible decision served", registry=REGISTRY)
ready = Gauge("resched_ready", "1 when models are loaded and warmed and the database is reachable", registry=REGISTRY)
shadow_gap = Histogram("resched_shadow_gap", "Relative gap of served objectives to the shadow MILP",
                       buckets=(0.0, 0.001, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0), registry=REGISTRY)
shadow_gap_last = Gauge("resched_shadow_gap_last", "Relative gap of the last shadow-checked decision", registry=REGISTRY)

certified_gap = Histogram("resched_certified_gap_ratio",
                          "Proven relative gap of each served schedule to the optimum: (objective - bound) / objective",
                          buckets=(0.0, 0.0001, 0.0005, 0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 1.0),
                          registry=REGISTRY)
POLISH_OUTCOMES = ("improved", "unchanged", "failed", "skipped")
polish_total = Counter("resched_polish", "MILP polishes of served schedules by outcome", ["outcome"], registry=REGISTRY)

for _o in POLISH_OUTCOMES:
    polish_total.labels(_o)
for _o in OUTCOMES:  # export zeros so dashboards see every series from the start
    requests_total.labels(_o)
for _s in STAGES:
    stage_seconds.labels(_s)


def exposition() -> tuple[bytes, str]:
    """The text exposition of :data:`REGISTRY` and its content type."""
    return generate_latest(REGISTRY), CONTENT_TYPE_LATEST
