# Production-like stack on one host: console + PostgreSQL + Redis + one simulated robot.
#   export PNEUMARM_SECRET_KEY=$(python -c 'import secrets; print(secrets.token_urlsafe(48))')
#   export POSTGRES_PASSWORD=$(python -c 'import secrets; print(secrets.token_urlsafe(24))')
#   docker compose -f docker/compose.yml up -d --build
# then create users and the robot (see docs/operations.md, "Docker") and set PNEUMARM_ROBOT_TOKEN.
name: pneumarm

x-console-env: &console-env
  PNEUMARM_MODE: production
  PNEUMARM_SECRET_KEY: ${PNEUMARM_SECRET_KEY:?set PNEUMARM_SECRET_KEY}
  PNEUMARM_DATABASE_URL: postgresql+psycopg://pneumarm:${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}@postgres:5432/pneumarm
  PNEUMARM_REDIS_URL: redis://redis:6379/0
  PNEUMARM_ALLOWED_HOSTS: ${PNEUMARM_ALLOWED_HOSTS:-localhost,127.0.0.1,console}
  PNEUMARM_COOKIE_SECURE: "true"

services:
  postgres:
    image: postgres:16-bookworm
    restart: unless-stopped
    environment:
      POSTGRES_DB: pneumarm
      POSTGRES_USER: pneumarm
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:?set POSTGRES_PASSWORD}
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U pneumarm -d pneumarm"]
      interval: 5s
      timeout: 3s
      retries: 20

  redis:
    image: redis:7.4-alpine
    restart: unless-stopped
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20

  migrate:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: pneumarm:local
    command: ["pneumarm", "db", "upgrade"]
    environment: *console-env
    depends_on:
      postgres:
        condition: service_healthy
    restart: "no"

  console:
    image: pneumarm:local
    restart: unless-stopped
    command: ["pneumarm", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *console-env
      PNEUMARM_AUTO_MIGRATE: "false"
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      migrate:
        condition: service_completed_successfully
      postgres:
        condition: service_healthy
      redis:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/readyz', timeout=2).status == 200 else 1)"]
      interval: 10s
      timeout: 3s
      start_period: 20s
      retries: 5

  robot-sim:
    image: pneumarm:local
    restart: unless-stopped
    # one simulated robot: the controller process with the digital twin (issue 5 provides the
    # command; the token comes from `pneumarm robots create`, see docs/operations.md)
    command: ["pneumarm", "controller", "--sim", "--server", "ws://console:8000"]
    environment:
      PNEUMARM_ROBOT_TOKEN: ${PNEUMARM_ROBOT_TOKEN:-}
      PNEUMARM_DATA_DIR: /data
    depends_on:
      console:
        condition: service_healthy
    healthcheck:
      # the process is alive (a richer check arrives with the controller link, issue 5)
      test: ["CMD", "python", "-c", "import os; os.kill(1, 0)"]
      interval: 15s
      timeout: 3s
      retries: 3

volumes:
  pgdata:
