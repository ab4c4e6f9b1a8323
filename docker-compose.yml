# The whole stack on one machine: PostgreSQL, a one-shot migration, the service, Prometheus and Grafana.
#
#   cp .env.example .env        # then set the passwords and the API key in .env (never commit .env)
#   docker-compose up -d --build    # or: docker compose up -d --build
#
# Order: postgres healthy -> migrate (`resched db upgrade`) exits 0 -> resched starts (it does not migrate
# itself here, RESCHED_MIGRATE_ON_STARTUP=false, so replicas never race a migration). See docs/deploy.md.
# Validated in CI with `docker-compose --env-file .env.example config` (tests/deploy).

x-resched-image: &resched-image
  image: ${RESCHED_IMAGE:-resched:local}
  build:
    context: .
  init: true   # a tiny init as PID 1 forwards SIGTERM to uvicorn and reaps any child process

x-resched-database: &resched-database
  # The password goes into a URL: URL-encode it if it has characters other than [A-Za-z0-9._~-].
  DATABASE_URL: postgresql+psycopg://${POSTGRES_USER:-resched}:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}@postgres:5432/${POSTGRES_DB:-resched}

services:
  postgres:
    image: postgres:15-bookworm
    restart: unless-stopped
    environment:
      POSTGRES_USER: ${POSTGRES_USER:-resched}
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD in .env}
      POSTGRES_DB: ${POSTGRES_DB:-resched}
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U \"$$POSTGRES_USER\" -d \"$$POSTGRES_DB\" -h 127.0.0.1"]
      interval: 5s
      timeout: 5s
      retries: 20
      start_period: 10s

  migrate:
    <<: *resched-image
    command: ["resched", "db", "upgrade"]
    restart: "no"
    environment:
      <<: *resched-database
    depends_on:
      postgres:
        condition: service_healthy

  resched:
    <<: *resched-image
    command: ["resched", "serve", "--host", "0.0.0.0", "--port", "8000"]
    restart: unless-stopped
    environment:
      <<: *resched-database
      RESCHED_API_KEY: ${RESCHED_API_KEY:?set RESCHED_API_KEY in .env}
      # Optional keys with roles (JSON, docs/service.md "Keys and roles"); empty: only RESCHED_API_KEY.
      RESCHED_API_KEYS: ${RESCHED_API_KEYS:-}
      RESCHED_MIGRATE_ON_STARTUP: "false"
      RESCHED_CASE: ${RESCHED_CASE:-beijing}
      RESCHED_HORIZON: ${RESCHED_HORIZON:-40}
      RESCHED_BUDGET_S: ${RESCHED_BUDGET_S:-22}
      RESCHED_MAX_CONCURRENCY: ${RESCHED_MAX_CONCURRENCY:-2}
      RESCHED_QUEUE_SIZE: ${RESCHED_QUEUE_SIZE:-64}
      RESCHED_QUEUE_WAIT_S: ${RESCHED_QUEUE_WAIT_S:-90}
      RESCHED_RETENTION_DAYS: ${RESCHED_RETENTION_DAYS:-30}
      RESCHED_LOG_FORMAT: ${RESCHED_LOG_FORMAT:-text}
      RESCHED_SHADOW_MILP: ${RESCHED_SHADOW_MILP:-false}
      RESCHED_GRACEFUL_SHUTDOWN_S: "30"
    ports:
      - "${RESCHED_PUBLISH:-127.0.0.1:8000}:8000"
    volumes:
      - resched-data:/var/lib/resched
    # Longer than RESCHED_GRACEFUL_SHUTDOWN_S: docker sends SIGKILL only after uvicorn had its time to drain.
    stop_grace_period: 40s
    depends_on:
      postgres:
        condition: service_healthy
      migrate:
        condition: service_completed_successfully

  prometheus:
    image: prom/prometheus:v2.53.2
    restart: unless-stopped
    command:
      - --config.file=/etc/prometheus/prometheus.yml
      - --storage.tsdb.path=/prometheus
      - --storage.tsdb.retention.time=${PROMETHEUS_RETENTION:-30d}
    volumes:
      - ./deploy/prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - ./deploy/prometheus/alerts.yml:/etc/prometheus/alerts.yml:ro
      - prometheus-data:/prometheus
    ports:
      - "${PROMETHEUS_PUBLISH:-127.0.0.1:9090}:9090"
    depends_on:
      - resched

  grafana:
    image: grafana/grafana-oss:11.2.2
    restart: unless-stopped
    environment:
      GF_SECURITY_ADMIN_USER: ${GRAFANA_ADMIN_USER:-admin}
      GF_SECURITY_ADMIN_PASSWORD: ${GRAFANA_ADMIN_PASSWORD:?set GRAFANA_ADMIN_PASSWORD in .env}
      GF_USERS_ALLOW_SIGN_UP: "false"
      GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH: /var/lib/grafana/dashboards/resched.json
    volumes:
      - ./deploy/grafana/provisioning:/etc/grafana/provisioning:ro
      - ./deploy/grafana/dashboards:/var/lib/grafana/dashboards:ro
      - grafana-data:/var/lib/grafana
    ports:
      - "${GRAFANA_PUBLISH:-127.0.0.1:3000}:3000"
    depends_on:
      - prometheus

volumes:
  postgres-data:
  resched-data:
  prometheus-data:
  grafana-data:
