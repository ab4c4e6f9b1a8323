# The service: one uvicorn process per pod (`resched serve`, workers=1); scale with replicas (hpa.yaml), all
# sharing one PostgreSQL. Idempotent request_id holds across replicas by a unique constraint in the database.
#
# Shutdown: the pod leaves the Service endpoints while preStop sleeps (20 s, so no new request is routed
# to it), then uvicorn gets SIGTERM and drains in-flight requests for RESCHED_GRACEFUL_SHUTDOWN_S (30 s).
# terminationGracePeriodSeconds (60 s) covers both with margin before SIGKILL.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: resched
  labels:
    app.kubernetes.io/name: resched
    app.kubernetes.io/component: api
spec:
  # No `replicas`: the HPA owns the count (hpa.yaml). A replicas field here would reset the scale to its value
  # on every `kubectl apply`, scaling down under load in the middle of a roll-out.
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: resched
      app.kubernetes.io/component: api
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: resched
        app.kubernetes.io/component: api
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 60
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: resched
              app.kubernetes.io/component: api
      containers:
        - name: resched
          image: resched
          # The image's CMD, spelled out: one process, one uvicorn worker (a test checks it against README).
          command: ["resched", "serve", "--host", "0.0.0.0", "--port", "8000"]
          ports:
            - name: http
              containerPort: 8000
              protocol: TCP
          envFrom:
            - configMapRef:
                name: resched-config
          env:
            - name: DATABASE_URL
              valueFrom:
                secretKeyRef:
                  name: resched
                  key: DATABASE_URL
            - name: RESCHED_API_KEY
              valueFrom:
                secretKeyRef:
                  name: resched
                  key: RESCHED_API_KEY
            # Keys with roles (JSON; docs/service.md): optional, the Secret may leave it out.
            - name: RESCHED_API_KEYS
              valueFrom:
                secretKeyRef:
                  name: resched
                  key: RESCHED_API_KEYS
                  optional: true
            # Native thread pools sized to the CPU limit; torch's own count is RESCHED_TORCH_THREADS.
            - name: OMP_NUM_THREADS
              value: "1"
            - name: MKL_NUM_THREADS
              value: "1"
            - name: OPENBLAS_NUM_THREADS
              value: "1"
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "2"
              memory: 2Gi
          # /healthz answers as soon as uvicorn listens (models load in the background); the startup probe
          # holds liveness off while the process imports torch and connects.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 36
          # /readyz: models loaded and warmed by one real solve, database reachable. A pod that is not ready
          # gets no traffic but is not restarted (a database outage must not restart every pod).
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
            successThreshold: 1
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 6
          lifecycle:
            preStop:
              exec:
                command: ["sleep", "20"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
            - name: data
              mountPath: /var/lib/resched
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 256Mi
        - name: data
          emptyDir:
            sizeLimit: 1Gi
