# syntax=docker/dockerfile:1
# Pneumarm console server (and the controller, which shares the distribution).
# Build from the repository root:   docker build -f docker/Dockerfile -t pneumarm .
# Stages: 1) the SPA (frontend/, built with Node; a placeholder page if frontend/ is absent),
#         2) a virtualenv with the project installed, 3) a slim runtime as a non-root user.

# ---- 1. frontend --------------------------------------------------------------------------
FROM node:20-bookworm-slim AS frontend
WORKDIR /src
COPY . .
RUN set -eu; \
    if [ -f frontend/package.json ]; then \
      cd frontend && (npm ci --no-audit --no-fund || npm install --no-audit --no-fund) \
      && npm run build; \
    else \
      mkdir -p frontend/dist \
      && printf '<!doctype html><title>Pneumarm</title><p>Console UI not built.</p>\n' \
         > frontend/dist/index.html; \
    fi

# ---- 2. python build ----------------------------------------------------------------------
FROM python:3.11-slim-bookworm AS build
ENV PIP_DISABLE_PIP_VERSION_CHECK=1 PIP_NO_CACHE_DIR=1
WORKDIR /src
COPY pyproject.toml README.md ./
COPY controller ./controller
COPY backend ./backend
COPY pneumarm ./pneumarm
COPY benchmarks ./benchmarks
COPY migrations ./migrations
RUN python -m venv /opt/venv && /opt/venv/bin/pip install --upgrade pip && /opt/venv/bin/pip install .

# ---- 3. runtime ---------------------------------------------------------------------------
FROM python:3.11-slim-bookworm AS runtime
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PNEUMARM_DATA_DIR=/data \
    PNEUMARM_STATIC_DIR=/app/static
RUN groupadd --system --gid 10001 pneumarm \
    && useradd --system --uid 10001 --gid pneumarm --home-dir /data --shell /usr/sbin/nologin pneumarm \
    && mkdir -p /data /app \
    && chown pneumarm:pneumarm /data
COPY --from=build /opt/venv /opt/venv
COPY --from=frontend /src/frontend/dist /app/static
USER pneumarm:pneumarm
WORKDIR /data
VOLUME ["/data"]
EXPOSE 8000
HEALTHCHECK --interval=15s --timeout=3s --start-period=20s --retries=3 \
  CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=2).status == 200 else 1)"]
CMD ["pneumarm", "serve", "--host", "0.0.0.0", "--port", "8000"]
