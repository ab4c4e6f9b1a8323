# syntax=docker/dockerfile:1
# The rescheduling service: one uvicorn process (`resched serve`), CPU-only PyTorch, the bundled ensemble.
#
#   docker build -t resched:0.1.0 .
#   docker run --rm -p 8000:8000 resched:0.1.0            # SQLite under /var/lib/resched (a volume)
#   docker run --rm -p 8000:8000 -e DATABASE_URL=postgresql+psycopg://... resched:0.1.0
#
# Two stages: `build` installs into a virtual environment at /opt/venv; `runtime` copies only that venv and
# models/ onto a fresh slim image, so no compiler, pip cache, apt list or source tree reaches the final image.
# Both stages must use the same base: the venv's interpreter is a symlink to the base image's python.

ARG PYTHON_IMAGE=python:3.11-slim

# ---------------------------------------------------------------------------------------------- build
FROM ${PYTHON_IMAGE} AS build

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1

# Every dependency ships wheels for CPython 3.11 on amd64 and arm64; the compiler is there for the odd
# platform that has to build one from source. It stays in this stage.
RUN apt-get update \
 && apt-get install -y --no-install-recommends build-essential \
 && rm -rf /var/lib/apt/lists/*

RUN python -m venv /opt/venv
ENV PATH=/opt/venv/bin:$PATH

# torch first and from the PyTorch CPU wheel index (for torch only): the PyPI wheel of the same version pulls
# several GB of CUDA libraries that this service never uses. The version is the one pinned in pyproject.toml;
# the lock below names the same build (torch==2.13.0+cpu), already satisfied.
ARG TORCH_VERSION=2.13.0
RUN pip install --index-url https://download.pytorch.org/whl/cpu "torch==${TORCH_VERSION}"

# Dependencies from the lock, before any code: this layer is rebuilt only when the lock changes, not on every
# code edit. --no-deps: exactly what the lock names (serving plus the PostgreSQL driver), nothing else.
WORKDIR /src
COPY requirements/serve.txt ./requirements/serve.txt
RUN pip install --no-deps -r requirements/serve.txt

# The package (its case data ships inside service/) with the PostgreSQL driver; its dependencies are all in the
# lock already (--no-deps, then pip check says so). Not editable: the source tree is not copied to the final image.
COPY pyproject.toml README.md ./
COPY service ./service
RUN pip install --no-deps ".[postgres]" && pip check

# -------------------------------------------------------------------------------------------- runtime
FROM ${PYTHON_IMAGE} AS runtime

# The source revision shown in resched_build_info: docker build --build-arg REVISION=$(git rev-parse HEAD) .
ARG REVISION=unknown

LABEL org.opencontainers.image.title="resched" \
      org.opencontainers.image.revision="${REVISION}" \
      org.opencontainers.image.description="Real-time train rescheduling service (learning-based MPC)"

# One uvicorn process per container; scale with containers. One thread per native library by default so
# that replicas on one node do not oversubscribe it (raise RESCHED_TORCH_THREADS/RESCHED_HIGHS_THREADS and
# the CPU limit together). The data directory holds the default SQLite database; use PostgreSQL
# (DATABASE_URL) for anything but a single container.
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    OMP_NUM_THREADS=1 \
    MKL_NUM_THREADS=1 \
    OPENBLAS_NUM_THREADS=1 \
    RESCHED_REVISION=${REVISION} \
    RESCHED_HOST=0.0.0.0 \
    RESCHED_PORT=8000 \
    RESCHED_DATA_DIR=/var/lib/resched \
    RESCHED_MODELS_DIR=/opt/resched/models \
    RESCHED_TORCH_THREADS=1 \
    RESCHED_HIGHS_THREADS=1

RUN groupadd --system --gid 10001 resched \
 && useradd --system --uid 10001 --gid resched --home-dir /var/lib/resched --no-create-home \
            --shell /usr/sbin/nologin resched \
 && mkdir -p /var/lib/resched \
 && chown resched:resched /var/lib/resched

# Read-only for the service user: code and models belong to root.
COPY --from=build /opt/venv /opt/venv
COPY models/ /opt/resched/models/

USER 10001:10001
WORKDIR /var/lib/resched
VOLUME ["/var/lib/resched"]
EXPOSE 8000

# /healthz says the process is alive (it answers while the models load); readiness (/readyz) is for load
# balancers and Kubernetes, not for this check. python, because the slim image has no curl.
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"]

# Exec form: uvicorn is PID 1 and receives SIGTERM itself, then drains in-flight requests for
# RESCHED_GRACEFUL_SHUTDOWN_S. The same command as README.md and deploy/serve_command.txt (a test checks).
CMD ["resched", "serve", "--host", "0.0.0.0", "--port", "8000"]
