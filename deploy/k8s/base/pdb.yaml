# Voluntary disruptions (node drains) leave at least one ready replica.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: resched
  labels:
    app.kubernetes.io/name: resched
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: resched
      app.kubernetes.io/component: api
