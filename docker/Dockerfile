# roomrec daemon image. Build from the repository root:
#   docker build -f docker/Dockerfile -t roomrec:1 .
# Two stages: the builder makes the project's wheel; the runtime installs it (no sources, no
# build tools) and compiles the recognition kernels, as the user that runs the daemon, into
# the cache the daemon loads at start.

# ---- builder: the wheel (migrations/ goes in as the package roomrec_migrations) -----------
FROM python:3.11.11-slim-bookworm AS builder
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
COPY pyproject.toml README.md /src/
COPY roomrec_core /src/roomrec_core
COPY service /src/service
COPY roomrec_eval /src/roomrec_eval
COPY roomrec_client /src/roomrec_client
COPY migrations /src/migrations
RUN ln -s migrations /src/roomrec_migrations \
    && pip wheel --no-deps --wheel-dir /wheels /src

# ---- runtime ----------------------------------------------------------------------------------
FROM python:3.11.11-slim-bookworm AS runtime
# The commit built (docker build --build-arg GIT_SHA=$(git rev-parse HEAD) ...), shown in
# roomrec_build_info and GET /v1/version; "unknown" without it.
ARG GIT_SHA=""
# NUMBA_CPU_NAME=generic: the kernels cached at build time stay valid on any x86-64 host
# (numba would otherwise recompile them for the host's CPU at the first start). Logs: JSON
# lines whether or not the container has a terminal (docker run -t).
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    ROOMREC_HOST=0.0.0.0 \
    ROOMREC_PORT=8080 \
    ROOMREC_LOG_FORMAT=json \
    ROOMREC_GIT_SHA=${GIT_SHA} \
    NUMBA_CACHE_DIR=/opt/roomrec/numba-cache \
    NUMBA_CPU_NAME=generic

# The user first, so that the kernel cache is its own.
RUN useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin roomrec \
    && mkdir -p /data "$NUMBA_CACHE_DIR" \
    && chown roomrec:roomrec /data "$NUMBA_CACHE_DIR"
COPY --from=builder /wheels /tmp/wheels
RUN pip install "$(ls /tmp/wheels/roomrec-*.whl)[postgres]" \
    && rm -rf /tmp/wheels

USER roomrec
# Compile every recognition kernel into $NUMBA_CACHE_DIR as the runtime user: the daemon
# loads them from there at start (0.2 s) instead of compiling them (6 s).
RUN python -c "from roomrec_core import kernels; kernels.warm_up()" \
    && test -n "$(ls -A "$NUMBA_CACHE_DIR")"

WORKDIR /data
VOLUME ["/data"]
EXPOSE 8080

# Ready (migrated, kernels loaded, pending scans processed, the database takes a write).
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8080/readyz', timeout=4).status != 200)"]

# The daemon stops within 5 s of SIGTERM (running jobs stop at their next step).
STOPSIGNAL SIGTERM
# Listening on 0.0.0.0, the daemon starts only protected: an API key in the database
# (docker run ... roomrec keys create --db /data/roomrec.db --role admin --name ops) or
# ROOMREC_ADMIN_TOKEN; otherwise it exits saying so (append --insecure to serve openly).
CMD ["roomrec", "serve", "--db", "/data/roomrec.db", "--host", "0.0.0.0", "--port", "8080"]
