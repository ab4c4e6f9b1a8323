# Prometheus on Kubernetes: discovers every pod of the service (each pod is one uvicorn process with its own
# registry, so each is scraped on its own; sum across pods in queries). Pods opt in with the annotations of
# deploy/k8s/base/deployment.yaml (prometheus.io/scrape, prometheus.io/port, prometheus.io/path).
# With the Prometheus Operator use a PodMonitor selecting app.kubernetes.io/name=resched instead.
# The job name must stay `resched`: alerts.yml selects on it.
global:
  scrape_interval: 15s
  evaluation_interval: 15s

rule_files:
  - alerts.yml

scrape_configs:
  - job_name: resched
    kubernetes_sd_configs:
      - role: pod
    relabel_configs:
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name]
        regex: resched
        action: keep
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_scrape]
        regex: "true"
        action: keep
      - source_labels: [__meta_kubernetes_pod_annotation_prometheus_io_path]
        regex: (.+)
        target_label: __metrics_path__
      - source_labels: [__address__, __meta_kubernetes_pod_annotation_prometheus_io_port]
        regex: ([^:]+)(?::\d+)?;(\d+)
        replacement: $1:$2
        target_label: __address__
      - source_labels: [__meta_kubernetes_namespace]
        target_label: namespace
      - source_labels: [__meta_kubernetes_pod_name]
        target_label: pod
