"""deploy/prometheus: promtool accepts the configs and rules, the rule unit tests pass, and the alerts the
issue asks for exist with sane thresholds."""

from __future__ import annotations

import subprocess

import pytest

from service.observability.metrics import STAGE_BUCKETS
from service.settings import Settings
from tests.deploy.contract import CONTROL_STEP_S, PROMETHEUS, load_yaml_documents

ALERTS = PROMETHEUS / "alerts.yml"


def _promtool(promtool: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([promtool, *args], cwd=PROMETHEUS, capture_output=True, text=True, timeout=60)


def test_check_config_compose(promtool):
    out = _promtool(promtool, "check", "config", "prometheus.yml")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "SUCCESS" in out.stdout + out.stderr


def test_check_config_kubernetes(promtool):
    out = _promtool(promtool, "check", "config", "scrape-kubernetes.yml")
    text = out.stdout + out.stderr
    if out.returncode != 0 and "kubernetes_sd_configs not found" in text:
        # Debian builds Prometheus without the Kubernetes discovery plug-in; the file is fine for upstream.
        pytest.skip("this promtool is built without kubernetes_sd_configs (Debian): scrape-kubernetes.yml not checked")
    assert out.returncode == 0, text


def test_check_rules(promtool):
    out = _promtool(promtool, "check", "rules", "alerts.yml")
    assert out.returncode == 0, out.stdout + out.stderr


def test_rule_unit_tests(promtool):
    out = _promtool(promtool, "test", "rules", "alerts.test.yml")
    assert out.returncode == 0, out.stdout + out.stderr


def _rules() -> dict[str, dict]:
    (doc,) = load_yaml_documents(ALERTS)
    return {r["alert"]: r for g in doc["groups"] for r in g["rules"]}


def test_required_alerts_exist():
    rules = _rules()
    for name in (
        "ReschedNoRecentDecision",
        "ReschedFallbackShareHigh",
        "ReschedLatencyP50High",
        "ReschedLatencyP95High",
        "ReschedNotReady",
    ):
        assert name in rules, name
    for name, r in rules.items():
        assert r["labels"]["severity"] in ("critical", "warning", "info"), name
        assert r["annotations"]["summary"] and r["annotations"]["description"], name


def test_no_decision_alert_is_two_control_steps():
    expr = _rules()["ReschedNoRecentDecision"]["expr"]
    assert f"> 2 * {CONTROL_STEP_S}" in expr
    assert "resched_last_decision_timestamp_seconds" in expr
    assert "max by" in expr, "aggregated over replicas: one pod may not see every step"


def test_fallback_share_is_a_ratio_of_decisions():
    expr = _rules()["ReschedFallbackShareHigh"]["expr"]
    assert 'source=~"fallback:.*"' in expr and expr.count("resched_decisions_total") == 2


def _threshold(expr: str) -> float:
    return float(expr.rsplit(">", 1)[1])


def test_latency_alerts_watch_the_median_and_the_budget():
    """The median against the polish cap (the typical answer), the p95 against the control budget: answers the
    budget by need extends (up to POLISH_MAX_S) stay below it, and each threshold is a bucket edge, so the alert
    reads exactly whether more than half (one in 20) of the answers took longer."""
    rules, defaults = _rules(), Settings.model_fields
    p50, p95 = rules["ReschedLatencyP50High"]["expr"], rules["ReschedLatencyP95High"]["expr"]
    assert "histogram_quantile(0.5," in p50 and "histogram_quantile(0.95," in p95
    assert 'stage="total"' in p50 and 'stage="total"' in p95
    assert _threshold(p50) == defaults["polish_s"].default
    assert _threshold(p95) == defaults["budget_s"].default > defaults["polish_max_s"].default + 1
    assert {_threshold(p50), _threshold(p95)} <= set(STAGE_BUCKETS)


def test_out_of_distribution_alert_is_a_lasting_share_of_answers():
    rule = _rules()["ReschedOutOfDistribution"]
    expr = rule["expr"]
    assert "resched_out_of_distribution_total" in expr and "resched_requests_total" in expr and "> 0.5" in expr
    assert rule["for"] == "30m", "one odd state is no alert: the share must last"


def test_both_scrape_configs_load_the_rules_and_name_the_job():
    for name in ("prometheus.yml", "scrape-kubernetes.yml"):
        (cfg,) = load_yaml_documents(PROMETHEUS / name)
        assert cfg["rule_files"] == ["alerts.yml"], name
        jobs = {j["job_name"]: j for j in cfg["scrape_configs"]}
        assert "resched" in jobs, f'{name}: alerts select job="resched"'
        assert jobs["resched"].get("metrics_path", "/metrics") == "/metrics"
