# roomrec daemon image. Build from the repository root:
#   docker build -f docker/Dockerfile -t roomrec .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    ROOMREC_HOST=0.0.0.0 \
    ROOMREC_PORT=8080 \
    NUMBA_CACHE_DIR=/app/.numba-cache

WORKDIR /app
# Build the wheel from the sources (migrations/ goes in as the package roomrec_migrations)
# and install it with the postgres extra; the sources are not kept in the image.
COPY pyproject.toml README.md /tmp/src/
COPY roomrec_core /tmp/src/roomrec_core
COPY service /tmp/src/service
COPY roomrec_eval /tmp/src/roomrec_eval
COPY migrations /tmp/src/migrations
RUN ln -s migrations /tmp/src/roomrec_migrations \
    && pip wheel --no-deps --wheel-dir /tmp/wheels /tmp/src \
    && pip install "$(ls /tmp/wheels/roomrec-*.whl)[postgres]" \
    && rm -rf /tmp/src /tmp/wheels
# Compile the recognition kernels into the image (the daemon would do it on start-up).
RUN python -c "from roomrec_core import kernels; kernels.warm_up()" \
    && chmod -R a+rX "$NUMBA_CACHE_DIR"

RUN useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin roomrec \
    && mkdir -p /data && chown roomrec /data
USER roomrec
VOLUME ["/data"]
EXPOSE 8080

HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD ["python", "-c", "import urllib.request,sys; sys.exit(urllib.request.urlopen('http://127.0.0.1:8080/healthz', timeout=4).status != 200)"]

# Listening on 0.0.0.0, the daemon starts only protected: an API key in the database
# (docker run ... roomrec keys create --db /data/roomrec.db --role admin --name ops) or
# ROOMREC_ADMIN_TOKEN; otherwise it exits saying so (append --insecure to serve openly).
CMD ["roomrec", "serve", "--db", "/data/roomrec.db", "--host", "0.0.0.0", "--port", "8080"]
