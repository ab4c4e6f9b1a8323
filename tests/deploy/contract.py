"""What the deployment files must agree on, written down once for the tests of tests/deploy.

The metric names are the contract agreed with the service (issue 4; service/observability/metrics.py), kept
here independently on purpose: a rename in the service breaks the dashboards and alerts, and a test here
says so. The serve command is quoted by README.md and lives in deploy/serve_command.txt.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[2]
DEPLOY = REPO / "deploy"
K8S = DEPLOY / "k8s"
PROMETHEUS = DEPLOY / "prometheus"
GRAFANA = DEPLOY / "grafana"

SERVE_COMMAND = (DEPLOY / "serve_command.txt").read_text().strip()
SERVE_ARGV = shlex.split(SERVE_COMMAND)
MIGRATE_ARGV = ["resched", "db", "upgrade"]

COUNTERS = {
    "resched_requests_total",
    "resched_decisions_total",
    "resched_model_reloads_total",
    "resched_retention_deleted_total",
    "resched_polish_total",
    "resched_polish_extended_total",
    "resched_out_of_distribution_total",
}
GAUGES = {
    "resched_model_loaded",
    "resched_last_decision_timestamp_seconds",
    "resched_ready",
    "resched_shadow_gap_last_ratio",
    "resched_in_flight",
    "resched_queue_depth",
    "resched_build_info",
    "resched_model_reload_failed",
}
HISTOGRAMS = {
    "resched_stage_seconds",
    "resched_ensemble_attempts",
    "resched_lp_iterations",
    "resched_shadow_gap_ratio",
    "resched_certified_gap_ratio",
}
HISTOGRAM_SUFFIXES = ("_bucket", "_sum", "_count")
#: prometheus_client's process and platform collectors (on Linux).
PROCESS = {
    "process_cpu_seconds_total",
    "process_resident_memory_bytes",
    "process_virtual_memory_bytes",
    "process_open_fds",
    "process_max_fds",
    "process_start_time_seconds",
    "python_info",
}

#: Every series name a query may use: counters and gauges as named, histograms with their suffixes.
EXPOSED = COUNTERS | GAUGES | PROCESS | {h + s for h in HISTOGRAMS for s in HISTOGRAM_SUFFIXES}

OUTCOMES = {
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
}
STAGES = {"queue", "convert", "validate", "assemble", "reduce", "infer", "solve", "persist", "total"}
PLAN = r"demand:(load@[\d.]+|line)|uniform:\d+"  # the demand-built plans (service.control.candidates)
SOURCE = re.compile(
    rf"^(network:\d+|{PLAN}|shift|fallback:(shift|keep_order|{PLAN}))(\+descent)?(\+polish)?$|^fallback:milp$"
)
CONTROL_STEP_S = 240


def load_yaml_documents(path: Path) -> list[dict]:
    """Every non-empty YAML document of ``path``."""
    with path.open() as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


# --------------------------------------------------------------------------- PromQL, as far as tests need

_STRING = re.compile(r'"(?:[^"\\]|\\.)*"|\'(?:[^\'\\]|\\.)*\'|`[^`]*`')
_MATCHERS = re.compile(r"\{[^{}]*\}")
_RANGE = re.compile(r"\[[^\]]*\]")
_GROUPING = re.compile(r"\b(by|without|on|ignoring|group_left|group_right)\s*\([^)]*\)", re.I)
_IDENT = re.compile(r"[A-Za-z_:][A-Za-z0-9_:]*")
_KEYWORDS = {
    "and",
    "or",
    "unless",
    "bool",
    "offset",
    "atan2",
    "inf",
    "nan",
    "by",
    "without",
    "on",
    "ignoring",
    "group_left",
    "group_right",
}


def metric_names(expr: str) -> set[str]:
    """Names of the series selected by a PromQL expression (functions, labels and keywords removed)."""
    s = _STRING.sub('""', expr)
    s = _MATCHERS.sub("", s)
    s = _RANGE.sub("", s)
    s = _GROUPING.sub(" ", s)
    s = re.sub(r"\b(\d+(ms|s|m|h|d|w|y))+\b", " ", s)  # durations (offset 5m, @ modifiers)
    s = re.sub(r"\b\d+(\.\d+)?([eE][+-]?\d+)?\b", " ", s)
    names = set()
    for m in _IDENT.finditer(s):
        word = m.group(0)
        rest = s[m.end() :].lstrip()
        if rest.startswith("("):  # a function call
            continue
        if word.lower() in _KEYWORDS:
            continue
        names.add(word)
    return names


GRAFANA_VARIABLES = {
    "$__rate_interval": "1m",
    "$__interval": "1m",
    "$__range": "1h",
    "$window": "1h",
    "${window}": "1h",
}


def grafana_to_promql(expr: str) -> str:
    """A dashboard expression with Grafana's variables replaced, so that Prometheus can parse it."""
    for var, value in sorted(GRAFANA_VARIABLES.items(), key=lambda kv: -len(kv[0])):
        expr = expr.replace(var, value)
    return expr  # $job, $instance only occur inside label-matcher strings
