# Alert rules of the rescheduling service. Checked in CI with `promtool check rules` and unit-tested with
# `promtool test rules alerts.test.yml` (tests/deploy). Every metric named here is part of the service's
# metrics contract (service/observability/metrics.py); a test keeps the two in step.
#
# The dispatch system POSTs a state every control step (240 s). Queries aggregate over all pods of the job:
# with N replicas behind a load balancer a single pod may see a request only every N x 240 s.
groups:
  - name: resched
    rules:
      - alert: ReschedNoRecentDecision
        # Two control steps (2 x 240 s) without a feasible decision served by any replica: trains run on a
        # plan nobody is updating. The gauge is 0 until the first decision, so a fresh deployment that never
        # decided fires too, which is intended (the dispatch system is not reaching it).
        expr: time() - max by (job) (resched_last_decision_timestamp_seconds{job="resched"}) > 2 * 240
        labels:
          severity: critical
        annotations:
          summary: "No successful rescheduling decision for {{ $value | humanizeDuration }}"
          description: >-
            No replica of {{ $labels.job }} served a feasible decision in the last two control steps (480 s).
            Check that the dispatch system reaches POST /reschedule (resched_requests_total by outcome) and
            that the service is ready (GET /readyz).

      - alert: ReschedFallbackShareHigh
        # Share of decisions that came from the fallback ladder (shifted plan, minimum units, MILP) rather
        # than an ensemble network. 30 min is about 7 control steps; a sustained share above a quarter means
        # the networks no longer fit the traffic (retrain) or the time budget is too tight.
        expr: |
          (
            sum by (job) (increase(resched_decisions_total{job="resched", source=~"fallback:.*"}[30m]))
          /
            sum by (job) (increase(resched_decisions_total{job="resched"}[30m]))
          ) > 0.25
        for: 30m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value | humanizePercentage }} of decisions come from fallbacks"
          description: >-
            More than 25 % of the decisions of the last 30 min were not from an ensemble network. See the
            "Decision sources" panel; consider retraining the ensemble or raising RESCHED_BUDGET_S.

      - alert: ReschedLatencyP50High
        # End-to-end median of POST /reschedule over the last hour above 5 s, the polish cap (RESCHED_POLISH_S):
        # at nominal demand most answers are certified well before it (p50 about 0.5-1 s), so the typical answer
        # is slow: the host is short of CPU, the thread settings are off, or the whole day's demand is far from
        # the training range (ReschedOutOfDistribution). The p95 is no guide to the typical answer: by design
        # about one in eight answers at nominal demand takes the budget by need, up to RESCHED_POLISH_MAX_S.
        expr: |
          histogram_quantile(0.5,
            sum by (job, le) (rate(resched_stage_seconds_bucket{job="resched", stage="total"}[1h]))
          ) > 5
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "median rescheduling latency {{ $value | humanizeDuration }}"
          description: >-
            The median total request time over the last hour is above the 5 s polish cap. Check the per-stage
            latency panel (solve vs infer vs persist), the CPU limits and thread settings, and whether the
            answers are out of distribution.

      - alert: ReschedLatencyP95High
        # End-to-end p95 of POST /reschedule over the last hour above 22 s, the control budget (RESCHED_BUDGET_S):
        # a control call ends within it, so one answer in 20 that takes longer waited in the queue for a solver
        # worker or took long to persist. Extended answers (up to RESCHED_POLISH_MAX_S = 20 s) stay below it.
        expr: |
          histogram_quantile(0.95,
            sum by (job, le) (rate(resched_stage_seconds_bucket{job="resched", stage="total"}[1h]))
          ) > 22
        for: 15m
        labels:
          severity: warning
        annotations:
          summary: "p95 rescheduling latency {{ $value | humanizeDuration }}"
          description: >-
            The 95th percentile of the total request time over the last hour is above the 22 s control budget:
            requests wait for a solver worker or persisting is slow. Check the queue and persist stages of the
            per-stage latency panel, RESCHED_MAX_CONCURRENCY against the pod's CPU, and the database.

      - alert: ReschedCertifiedGapHigh
        # Served schedules whose certified gap is above 1 % (issue 30: 99 % of the answers within it): the
        # service knows they may be far from the optimum even after the budget by need. A few a day are expected
        # on unusual demand; a steady share means the models or the time budget no longer fit. Not the answers
        # that reached RESCHED_POLISH_MAX_S above RESCHED_POLISH_TARGET_GAP (0.1 %): at nominal demand about
        # one in 15 does, at a certified 0.3 % and a true gap far below ("Polishes past the cap" panel).
        expr: |
          (
            1 - sum by (job) (increase(resched_certified_gap_ratio_bucket{job="resched", le="0.01"}[1h]))
              / sum by (job) (increase(resched_certified_gap_ratio_count{job="resched"}[1h]))
          ) > 0.05
        for: 1h
        labels:
          severity: warning
        annotations:
          summary: "{{ $value | humanizePercentage }} of answers are certified above 1 %"
          description: >-
            More than 5 % of the schedules served in the last hour have a certified gap above 1 % after the
            polish (quality.certified_gap_pct; quality.extended says how long each polished). See the
            "Certified gap" and "Polishes past the cap" panels; check the demand against the training range,
            the CPU limits, or raise RESCHED_POLISH_MAX_S with RESCHED_BUDGET_S.

      - alert: ReschedNotReady
        # A process that is up but not ready: models failed to load or warm, or the database is unreachable.
        # Kubernetes takes such a pod out of the Service; this says why the capacity is gone.
        expr: resched_ready{job="resched"} == 0
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.instance }} is not ready"
          description: >-
            resched_ready has been 0 for 5 min on {{ $labels.instance }}. GET /readyz names the cause
            (models state and error, database reachability).

      - alert: ReschedNoReadyReplica
        # No replica ready at all, or none scraped (absent): nobody can answer the dispatch system.
        expr: max by (job) (resched_ready{job="resched"}) == 0 or absent(resched_ready{job="resched"})
        for: 2m
        labels:
          severity: critical
        annotations:
          summary: "No ready replica of the rescheduling service"
          description: >-
            Either every replica reports resched_ready = 0 or Prometheus scrapes none. Check the pods /
            containers and GET /readyz.

      - alert: ReschedErrors
        # Outcome "error" is a bug by contract (no input should produce a 5xx).
        expr: sum by (job) (increase(resched_requests_total{job="resched", outcome="error"}[15m])) > 0
        labels:
          severity: warning
        annotations:
          summary: "POST /reschedule answered with server errors"
          description: >-
            Requests that ended in outcome "error" in the last 15 min: {{ $value }}. The service logs carry the
            traceback; the stored request (body hash) reproduces it.

      - alert: ReschedBudgetExhausted
        # Answers without a schedule because the time budget ran out (not a proof of infeasibility): the
        # solvers need more time than RESCHED_BUDGET_S allows, or the host is starved of CPU.
        expr: sum by (job) (increase(resched_requests_total{job="resched", outcome="budget_exhausted"}[30m])) > 0
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} answers ran out of time budget in 30 min"
          description: >-
            POST /reschedule answered status budget_exhausted (no schedule) in the last 30 min. Check CPU
            limits and thread settings, the "Latency by stage" panel, and RESCHED_BUDGET_S.

      - alert: ReschedOverloaded
        # 429s: the admission queue was full or a request waited past RESCHED_QUEUE_WAIT_S. The defaults
        # absorb bursts of 8 concurrent clients without one (the last waits behind at most three calls of up to
        # the 22 s budget, 66 s < 90 s), so any 429 means capacity is short.
        expr: sum by (job) (increase(resched_requests_total{job="resched", outcome="overloaded"}[15m])) > 0
        labels:
          severity: warning
        annotations:
          summary: "{{ $value }} requests refused with 429 in 15 min"
          description: >-
            The admission queue refused requests (full, or the wait passed its deadline). See the "Queue depth
            and in flight" panel; add replicas or raise RESCHED_MAX_CONCURRENCY with the CPU limit.

      - alert: ReschedModelReloadFailed
        # The last model reload (POST /models/reload or SIGHUP) failed; the previous set is still served.
        expr: max by (job, instance) (resched_model_reload_failed{job="resched"}) == 1
        labels:
          severity: warning
        annotations:
          summary: "Model reload failed on {{ $labels.instance }}"
          description: >-
            The new model set did not verify or warm; {{ $labels.instance }} keeps serving the previous set.
            GET /models shows the error (reload.error).

      - alert: ReschedOutOfDistribution
        # More than half of the answers of the last 30 min came from states unlike the networks' training data
        # (quality.in_distribution.verdict = out), and that for 30 min: about 15 control steps in a row of demand
        # outside the trained range (an event, a holiday, a disruption on a parallel line). One odd state is not
        # worth a page; a persistent one means the learned plans are less to be trusted and the data should grow.
        expr: |
          (
            sum by (job) (increase(resched_out_of_distribution_total{job="resched"}[30m]))
          /
            sum by (job) (increase(resched_requests_total{job="resched", outcome=~"ok|infeasible|budget_exhausted"}[30m]))
          ) > 0.5
        for: 30m
        labels:
          severity: warning
        annotations:
          summary: "{{ $value | humanizePercentage }} of answers from states outside the training distribution"
          description: >-
            More than half of the answers of the last 30 min, for 30 min, were for states whose reduced form lies
            outside the networks' training distribution. Check the certified gaps ("Answer quality" panels) and the
            demand; the service still checks every plan by the LP and polishes it, but retrain on such demand.
