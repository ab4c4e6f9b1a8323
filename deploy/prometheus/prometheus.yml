# Prometheus for the compose stack (docker-compose.yml): scrapes the service by its compose name.
# On Kubernetes use scrape-kubernetes.yml (pod discovery) with the same alerts.yml.
# Checked in CI with `promtool check config` (tests/deploy).
global:
  scrape_interval: 15s
  evaluation_interval: 15s
  external_labels:
    deployment: compose

rule_files:
  - alerts.yml

scrape_configs:
  - job_name: resched
    metrics_path: /metrics
    scrape_timeout: 10s
    static_configs:
      - targets: ["resched:8000"]

  - job_name: prometheus
    static_configs:
      - targets: ["localhost:9090"]
