# Scales on CPU (solves and inference are CPU-bound, one control call per core). Scale-down is slow: a new
# pod needs its models loaded and warmed before it serves, and a step arrives only every 240 s.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: resched
  labels:
    app.kubernetes.io/name: resched
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: resched
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 60
      policies:
        - type: Pods
          value: 2
          periodSeconds: 60
    scaleDown:
      stabilizationWindowSeconds: 600
      policies:
        - type: Pods
          value: 1
          periodSeconds: 120
