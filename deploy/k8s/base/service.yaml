# ClusterIP Service in front of the pods. ClientIP affinity keeps a dispatch system on one replica, so each
# request warm-starts from the basis of that client's previous request (consecutive states differ by one
# service); other replicas serve other clients and take over when that pod goes away.
apiVersion: v1
kind: Service
metadata:
  name: resched
  labels:
    app.kubernetes.io/name: resched
    app.kubernetes.io/component: api
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: resched
    app.kubernetes.io/component: api
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
  sessionAffinity: ClientIP
  sessionAffinityConfig:
    clientIP:
      timeoutSeconds: 3600
