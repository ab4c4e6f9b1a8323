# Grafana dashboard provisioning: loads every JSON under /var/lib/grafana/dashboards (mounted from
# deploy/grafana/dashboards by docker-compose.yml) into the folder "resched".
apiVersion: 1

providers:
  - name: resched
    folder: resched
    type: file
    disableDeletion: true
    allowUiUpdates: false
    updateIntervalSeconds: 60
    options:
      path: /var/lib/grafana/dashboards
      foldersFromFilesStructure: false
