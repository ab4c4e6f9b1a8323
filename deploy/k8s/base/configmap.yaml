# Settings of the service (RESCHED_* environment variables, see service/settings.py). Secrets (the database
# URL with its password, the API key) are in the Secret `resched` (secret.template.yaml), not here.
apiVersion: v1
kind: ConfigMap
metadata:
  name: resched-config
  labels:
    app.kubernetes.io/name: resched
data:
  RESCHED_CASE: beijing
  RESCHED_HORIZON: "40"
  RESCHED_BUDGET_S: "22"
  RESCHED_MILP_FALLBACK_S: "5"
  # The MILP polish after a learned plan (docs/service.md): its thread runs while the control call waits, so it
  # keeps to one core per control call. 0 turns it off (answers still carry the LP-relaxation certificate).
  RESCHED_POLISH_S: "5"
  RESCHED_MAX_CONCURRENCY: "2"
  # Requests beyond the workers wait in a FIFO queue (429 only when it is full or a wait passes the deadline).
  RESCHED_QUEUE_SIZE: "64"
  RESCHED_QUEUE_WAIT_S: "90"
  RESCHED_LOG_FORMAT: json
  RESCHED_TOP_K: "1"
  # One thread per native library and per control call: with RESCHED_MAX_CONCURRENCY = 2 the pod needs
  # two cores at most (the CPU limit). Raise these with the limit, not alone.
  RESCHED_TORCH_THREADS: "1"
  RESCHED_HIGHS_THREADS: "1"
  # The migration Job migrates before the roll-out; replicas starting at once must not race it.
  RESCHED_MIGRATE_ON_STARTUP: "false"
  # Time uvicorn gives in-flight requests after SIGTERM: more than the control budget (22 s: an answer the
  # budget by need extends to RESCHED_POLISH_MAX_S, and persisting). With the preStop pause it must fit in
  # terminationGracePeriodSeconds (deployment.yaml; a test checks).
  RESCHED_GRACEFUL_SHUTDOWN_S: "30"
  RESCHED_SHADOW_MILP: "false"
  # Requests and decisions older than this many days are deleted hourly (RESCHED_RETENTION_INTERVAL_S).
  RESCHED_RETENTION_DAYS: "30"
  # With the API key set, reads (schedules, network, models) need it too; probes and /metrics stay open.
  RESCHED_PROTECT_READS: "true"
