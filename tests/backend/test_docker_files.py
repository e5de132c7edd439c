"""docker/Dockerfile and docker/compose.yml carry the essentials (no Docker engine runs here)."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import yaml

DOCKER = Path(__file__).resolve().parents[2] / "docker"


def _instructions(text: str) -> list[tuple[str, str]]:
    joined = re.sub(r"\\\n", " ", text)
    out = []
    for line in joined.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def test_dockerfile_is_multi_stage_non_root_with_healthcheck() -> None:
    ins = _instructions((DOCKER / "Dockerfile").read_text())
    froms = [rest for word, rest in ins if word == "FROM"]
    assert len(froms) >= 3 and froms[0].startswith("node:") and " AS frontend" in froms[0]
    assert any("python:3.11" in f for f in froms[1:])
    assert all(":latest" not in f and ":" in f.split()[0] for f in froms)
    runtime = max(i for i, (w, _) in enumerate(ins) if w == "FROM")
    final = ins[runtime:]
    users = [rest for word, rest in final if word == "USER"]
    assert users and users[-1].split(":")[0] not in ("root", "0")
    assert any(w == "HEALTHCHECK" and "/healthz" in rest for w, rest in final)
    assert any(w == "COPY" and "--from=frontend" in rest for w, rest in final)
    assert any(w == "CMD" and "serve" in rest for w, rest in final)
    build = " ".join(rest for w, rest in ins if w == "RUN")
    assert "frontend/package.json" in build  # tolerates a missing frontend/


def _compose() -> dict[str, Any]:
    data: dict[str, Any] = yaml.safe_load((DOCKER / "compose.yml").read_text())
    return data


def test_compose_services_health_and_ordering() -> None:
    services = _compose()["services"]
    assert {"console", "postgres", "redis", "robot-sim", "migrate"} <= set(services)
    for name in ("console", "postgres", "redis", "robot-sim"):
        hc = services[name].get("healthcheck")
        assert hc and hc["test"], f"{name} has no healthcheck"
    console = services["console"]
    deps = console["depends_on"]
    assert deps["postgres"]["condition"] == "service_healthy"
    assert deps["redis"]["condition"] == "service_healthy"
    assert deps["migrate"]["condition"] == "service_completed_successfully"
    assert services["migrate"]["command"][-2:] == ["db", "upgrade"]
    assert services["migrate"]["depends_on"]["postgres"]["condition"] == "service_healthy"
    assert services["robot-sim"]["depends_on"]["console"]["condition"] == "service_healthy"
    assert "--sim" in services["robot-sim"]["command"]
    assert "/readyz" in " ".join(console["healthcheck"]["test"])


def test_compose_has_no_default_secrets_and_production_mode() -> None:
    text = (DOCKER / "compose.yml").read_text()
    env = _compose()["services"]["console"]["environment"]
    assert env["PNEUMARM_MODE"] == "production"
    assert env["PNEUMARM_COOKIE_SECURE"] == "true"
    assert ":?" in env["PNEUMARM_SECRET_KEY"]  # required, no fallback value
    assert "postgresql+psycopg://" in env["PNEUMARM_DATABASE_URL"]
    assert "${POSTGRES_PASSWORD:?" in text and "POSTGRES_PASSWORD: changeme" not in text
    for svc in _compose()["services"].values():
        image = svc.get("image", "")
        assert not image.endswith(":latest")
