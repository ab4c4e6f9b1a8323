# Unit tests of alerts.yml: `promtool test rules deploy/prometheus/alerts.test.yml` (run by tests/deploy).
# Series are sampled every minute; eval_time counts from 0.
rule_files:
  - alerts.yml

evaluation_interval: 1m

tests:
  # A healthy replica: decisions every 4 min from network 0, fast, ready. Nothing fires.
  - interval: 1m
    input_series:
      - series: 'resched_last_decision_timestamp_seconds{job="resched", instance="a:8000"}'
        values: '0 0 0 0 240 240 240 240 480 480 480 480 720 720 720 720 960 960 960 960 1200'
      - series: 'resched_decisions_total{job="resched", instance="a:8000", source="network:0"}'
        values: '0 0 0 0 1 1 1 1 2 2 2 2 3 3 3 3 4 4 4 4 5'
      - series: 'resched_ready{job="resched", instance="a:8000"}'
        values: '1x20'
      - series: 'resched_requests_total{job="resched", instance="a:8000", outcome="error"}'
        values: '0x20'
    alert_rule_test:
      - {eval_time: 20m, alertname: ReschedNoRecentDecision, exp_alerts: []}
      - {eval_time: 20m, alertname: ReschedFallbackShareHigh, exp_alerts: []}
      - {eval_time: 20m, alertname: ReschedNotReady, exp_alerts: []}
      - {eval_time: 20m, alertname: ReschedNoReadyReplica, exp_alerts: []}
      - {eval_time: 20m, alertname: ReschedErrors, exp_alerts: []}

  # The last decision at t = 60 s: quiet after one step (t = 5 min), firing after two (t = 10 min).
  # With two replicas, the one that decided recently keeps the alert quiet.
  - interval: 1m
    input_series:
      - series: 'resched_last_decision_timestamp_seconds{job="resched", instance="a:8000"}'
        values: '60x20'
      - series: 'resched_last_decision_timestamp_seconds{job="other", instance="b:8000"}'
        values: '60x20'
    alert_rule_test:
      - eval_time: 5m
        alertname: ReschedNoRecentDecision
        exp_alerts: []
      - eval_time: 10m
        alertname: ReschedNoRecentDecision
        exp_alerts:
          - exp_labels: {severity: critical, job: resched}
            exp_annotations:
              summary: "No successful rescheduling decision for 9m 0s"
              description: >-
                No replica of resched served a feasible decision in the last two control steps (480 s).
                Check that the dispatch system reaches POST /reschedule (resched_requests_total by outcome) and
                that the service is ready (GET /readyz).

  - interval: 1m
    input_series:
      - series: 'resched_last_decision_timestamp_seconds{job="resched", instance="a:8000"}'
        values: '60x20'
      - series: 'resched_last_decision_timestamp_seconds{job="resched", instance="b:8000"}'
        values: '60x8 540x12'
    alert_rule_test:
      - eval_time: 10m
        alertname: ReschedNoRecentDecision
        exp_alerts: []

  # Half of the decisions from fallbacks for an hour: fires once the share held for 30 min.
  - interval: 1m
    input_series:
      - series: 'resched_decisions_total{job="resched", instance="a:8000", source="network:0"}'
        values: '0+1x90'
      - series: 'resched_decisions_total{job="resched", instance="a:8000", source="fallback:shift"}'
        values: '0+1x90'
    alert_rule_test:
      - eval_time: 20m
        alertname: ReschedFallbackShareHigh
        exp_alerts: []
      - eval_time: 70m
        alertname: ReschedFallbackShareHigh
        exp_alerts:
          - exp_labels: {severity: warning, job: resched}
            exp_annotations:
              summary: "50% of decisions come from fallbacks"
              description: >-
                More than 25 % of the decisions of the last 30 min were not from an ensemble network. See the
                "Decision sources" panel; consider retraining the ensemble or raising RESCHED_BUDGET_S.

  # Normal operation at nominal demand: per minute 7 answers under 1 s and one extended to 20 s (the budget by
  # need). p50 interpolates to 4 / 7 = 0.57 s, p95 to 10 + 0.6 x 10 = 16 s: neither latency alert fires.
  - interval: 1m
    input_series:
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="1.0"}'
        values: '0+7x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="5.0"}'
        values: '0+7x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="10.0"}'
        values: '0+7x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="20.0"}'
        values: '0+8x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="30.0"}'
        values: '0+8x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="+Inf"}'
        values: '0+8x120'
    alert_rule_test:
      - {eval_time: 90m, alertname: ReschedLatencyP50High, exp_alerts: []}
      - {eval_time: 90m, alertname: ReschedLatencyP95High, exp_alerts: []}

  # Replica a: every request between 5 s and 10 s; replica b: all under 1 s, a third as many. Pooled over the
  # job, the median rank 2 of 4 per minute lies in a's bucket: 5 + (2 - 1) / 3 x 5 = 6.67 s, above 5 s.
  - interval: 1m
    input_series:
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="1.0"}'
        values: '0x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="5.0"}'
        values: '0x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="10.0"}'
        values: '0+3x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="+Inf"}'
        values: '0+3x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="b:8000", stage="total", le="1.0"}'
        values: '0+1x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="b:8000", stage="total", le="5.0"}'
        values: '0+1x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="b:8000", stage="total", le="10.0"}'
        values: '0+1x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="b:8000", stage="total", le="+Inf"}'
        values: '0+1x120'
    alert_rule_test:
      - eval_time: 90m
        alertname: ReschedLatencyP50High
        exp_alerts:
          - exp_labels: {severity: warning, job: resched}
            exp_annotations:
              summary: "median rescheduling latency 6.667s"
              description: >-
                The median total request time over the last hour is above the 5 s polish cap. Check the per-stage
                latency panel (solve vs infer vs persist), the CPU limits and thread settings, and whether the
                answers are out of distribution.
      - {eval_time: 90m, alertname: ReschedLatencyP95High, exp_alerts: []}

  # Per minute 9 answers under 1 s and one that waited in the queue, between 20 s and 30 s: p95 interpolates to
  # 20 + 0.5 x 10 = 25 s, above the 22 s budget; the median stays under 1 s.
  - interval: 1m
    input_series:
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="1.0"}'
        values: '0+9x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="20.0"}'
        values: '0+9x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="30.0"}'
        values: '0+10x120'
      - series: 'resched_stage_seconds_bucket{job="resched", instance="a:8000", stage="total", le="+Inf"}'
        values: '0+10x120'
    alert_rule_test:
      - {eval_time: 90m, alertname: ReschedLatencyP50High, exp_alerts: []}
      - eval_time: 90m
        alertname: ReschedLatencyP95High
        exp_alerts:
          - exp_labels: {severity: warning, job: resched}
            exp_annotations:
              summary: "p95 rescheduling latency 25s"
              description: >-
                The 95th percentile of the total request time over the last hour is above the 22 s control budget:
                requests wait for a solver worker or persisting is slow. Check the queue and persist stages of the
                per-stage latency panel, RESCHED_MAX_CONCURRENCY against the pod's CPU, and the database.

  # Job resched: one schedule in ten certified above 1 % (10 % > 5 %): fires once that has lasted an hour.
  # Job quiet: one in fifty above 1 % (2 %), and one in ten reaching POLISH_MAX_S above the 0.1 % target but
  # certified within 1 % (the budget by need at nominal demand): stays quiet.
  - interval: 5m
    input_series:
      - series: 'resched_certified_gap_ratio_bucket{job="resched", instance="a:8000", le="0.01"}'
        values: '0+9x36'
      - series: 'resched_certified_gap_ratio_count{job="resched", instance="a:8000"}'
        values: '0+10x36'
      - series: 'resched_certified_gap_ratio_bucket{job="quiet", instance="b:8000", le="0.01"}'
        values: '0+49x36'
      - series: 'resched_certified_gap_ratio_count{job="quiet", instance="b:8000"}'
        values: '0+50x36'
      - series: 'resched_polish_extended_total{job="quiet", instance="b:8000", ended="limit"}'
        values: '0+5x36'
    alert_rule_test:
      - {eval_time: 45m, alertname: ReschedCertifiedGapHigh, exp_alerts: []}
      - eval_time: 180m
        alertname: ReschedCertifiedGapHigh
        exp_alerts:
          - exp_labels: {severity: warning, job: resched}
            exp_annotations:
              summary: "10% of answers are certified above 1 %"
              description: >-
                More than 5 % of the schedules served in the last hour have a certified gap above 1 % after the
                polish (quality.certified_gap_pct; quality.extended says how long each polished). See the
                "Certified gap" and "Polishes past the cap" panels; check the demand against the training range,
                the CPU limits, or raise RESCHED_POLISH_MAX_S with RESCHED_BUDGET_S.

  # One of two replicas not ready: a warning for it, no critical. Both not ready: the critical too.
  - interval: 1m
    input_series:
      - series: 'resched_ready{job="resched", instance="a:8000"}'
        values: '0x10 0x10'
      - series: 'resched_ready{job="resched", instance="b:8000"}'
        values: '1x10 0x10'
    alert_rule_test:
      - eval_time: 8m
        alertname: ReschedNotReady
        exp_alerts:
          - exp_labels: {severity: warning, job: resched, instance: "a:8000"}
            exp_annotations:
              summary: "a:8000 is not ready"
              description: >-
                resched_ready has been 0 for 5 min on a:8000. GET /readyz names the cause
                (models state and error, database reachability).
      - eval_time: 8m
        alertname: ReschedNoReadyReplica
        exp_alerts: []
      - eval_time: 15m
        alertname: ReschedNoReadyReplica
        exp_alerts:
          - exp_labels: {severity: critical, job: resched}
            exp_annotations:
              summary: "No ready replica of the rescheduling service"
              description: >-
                Either every replica reports resched_ready = 0 or Prometheus scrapes none. Check the pods /
                containers and GET /readyz.

  # Nothing scraped at all: the absent() branch fires.
  - interval: 1m
    input_series:
      - series: 'up{job="resched", instance="a:8000"}'
        values: '0x10'
    alert_rule_test:
      - eval_time: 5m
        alertname: ReschedNoReadyReplica
        exp_alerts:
          - exp_labels: {severity: critical, job: resched}
            exp_annotations:
              summary: "No ready replica of the rescheduling service"
              description: >-
                Either every replica reports resched_ready = 0 or Prometheus scrapes none. Check the pods /
                containers and GET /readyz.

  # A server error: fires at once.
  - interval: 1m
    input_series:
      - series: 'resched_requests_total{job="resched", instance="a:8000", outcome="error"}'
        values: '0 0 0 1 1 1 1 1 1 1'
      - series: 'resched_requests_total{job="resched", instance="a:8000", outcome="ok"}'
        values: '0+1x10'
    alert_rule_test:
      - eval_time: 5m
        alertname: ReschedErrors
        exp_alerts:
          - exp_labels: {severity: warning, job: resched}
            exp_annotations:
              summary: "POST /reschedule answered with server errors"
              description: >-
                Requests that ended in outcome "error" in the last 15 min: 1. The service logs carry the
                traceback; the stored request (body hash) reproduces it.

  # An exhausted budget and a 429 each fire their alert; a failed reload fires until a reload succeeds.
  - interval: 1m
    input_series:
      - series: 'resched_requests_total{job="resched", instance="a:8000", outcome="budget_exhausted"}'
        values: '0 0 0 1 1 1 1 1 1 1 1'
      - series: 'resched_requests_total{job="resched", instance="a:8000", outcome="overloaded"}'
        values: '0x4 3 3 3 3 3 3'
      - series: 'resched_model_reload_failed{job="resched", instance="a:8000"}'
        values: '0 0 1 1 1 0 0 0 0 0 0'
    alert_rule_test:
      - {eval_time: 2m, alertname: ReschedBudgetExhausted, exp_alerts: []}
      - eval_time: 5m
        alertname: ReschedBudgetExhausted
        exp_alerts:
          - exp_labels: {severity: warning, job: resched}
            exp_annotations:
              summary: "1 answers ran out of time budget in 30 min"
              description: >-
                POST /reschedule answered status budget_exhausted (no schedule) in the last 30 min. Check CPU
                limits and thread settings, the "Latency by stage" panel, and RESCHED_BUDGET_S.
      - {eval_time: 3m, alertname: ReschedOverloaded, exp_alerts: []}
      - eval_time: 6m
        alertname: ReschedOverloaded
        exp_alerts:
          - exp_labels: {severity: warning, job: resched}
            exp_annotations:
              summary: "3 requests refused with 429 in 15 min"
              description: >-
                The admission queue refused requests (full, or the wait passed its deadline). See the "Queue depth
                and in flight" panel; add replicas or raise RESCHED_MAX_CONCURRENCY with the CPU limit.
      - {eval_time: 1m, alertname: ReschedModelReloadFailed, exp_alerts: []}
      - eval_time: 3m
        alertname: ReschedModelReloadFailed
        exp_alerts:
          - exp_labels: {severity: warning, job: resched, instance: "a:8000"}
            exp_annotations:
              summary: "Model reload failed on a:8000"
              description: >-
                The new model set did not verify or warm; a:8000 keeps serving the previous set.
                GET /models shows the error (reload.error).
      - {eval_time: 6m, alertname: ReschedModelReloadFailed, exp_alerts: []}

  # Out-of-distribution answers: every answer out for an hour fires (after 30 min of pending); a share of one in
  # four does not.
  - interval: 1m
    input_series:
      - series: 'resched_requests_total{job="resched", instance="a:8000", outcome="ok"}'
        values: '0+1x70'
      - series: 'resched_out_of_distribution_total{job="resched", instance="a:8000"}'
        values: '0+1x70'
    alert_rule_test:
      - {eval_time: 20m, alertname: ReschedOutOfDistribution, exp_alerts: []}
      - eval_time: 60m
        alertname: ReschedOutOfDistribution
        exp_alerts:
          - exp_labels: {severity: warning, job: resched}
            exp_annotations:
              summary: "100% of answers from states outside the training distribution"
              description: >-
                More than half of the answers of the last 30 min, for 30 min, were for states whose reduced form lies
                outside the networks' training distribution. Check the certified gaps ("Answer quality" panels) and the
                demand; the service still checks every plan by the LP and polishes it, but retrain on such demand.
  - interval: 1m
    input_series:
      - series: 'resched_requests_total{job="resched", instance="a:8000", outcome="ok"}'
        values: '0+4x70'
      - series: 'resched_out_of_distribution_total{job="resched", instance="a:8000"}'
        values: '0+1x70'
    alert_rule_test:
      - {eval_time: 60m, alertname: ReschedOutOfDistribution, exp_alerts: []}
