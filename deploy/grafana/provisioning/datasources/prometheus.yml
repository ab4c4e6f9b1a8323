# Grafana datasource provisioning: the Prometheus of docker-compose.yml. The dashboard does not name this
# datasource; it picks one through its `datasource` variable (default: this one), so it also imports into
# a Grafana with another Prometheus.
apiVersion: 1

datasources:
  - name: Prometheus
    uid: prometheus
    type: prometheus
    access: proxy
    url: http://prometheus:9090
    isDefault: true
    editable: false
    jsonData:
      timeInterval: 15s   # = the scrape interval, so $__rate_interval covers at least four samples
