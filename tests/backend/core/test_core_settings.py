"""Settings: validated at start, unsafe defaults refused outside dev mode."""

from __future__ import annotations

import stat
from pathlib import Path

import pytest

from backend.core.settings import Settings

STRONG = "k9Vq2LmX7pR4tZ8wN3bC6yH1jD5fG0sA-strong-secret"
PROD = {"mode": "production", "secret_key": STRONG, "allowed_hosts": ["console.clinic.example"]}


def test_dev_mode_generates_and_keeps_a_secret(tmp_path: Path) -> None:
    s1 = Settings(data_dir=tmp_path)
    key = s1.resolved_secret_key()
    assert len(key) >= 32
    path = tmp_path / "secret_key"
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert Settings(data_dir=tmp_path).resolved_secret_key() == key
    assert s1.secure_cookies is False
    assert s1.resolved_database_url == f"sqlite:///{(tmp_path / 'pneumarm.db').resolve()}"


def test_production_accepts_safe_settings(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path, **PROD)
    assert s.secure_cookies is True and s.resolved_secret_key() == STRONG
    assert not (tmp_path / "secret_key").exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"secret_key": None}, "PNEUMARM_SECRET_KEY is required"),
        ({"secret_key": "changeme"}, "PNEUMARM_SECRET_KEY is weak"),
        ({"secret_key": "a" * 64}, "PNEUMARM_SECRET_KEY is weak"),
        ({"cookie_secure": False}, "PNEUMARM_COOKIE_SECURE must be true"),
        ({"allowed_hosts": ["*"]}, "PNEUMARM_ALLOWED_HOSTS"),
        ({"allowed_origins": ["*"]}, "PNEUMARM_ALLOWED_ORIGINS"),
        ({"argon2_memory_kib": 1024}, "argon2"),
    ],
)
def test_production_refuses_unsafe_settings(tmp_path: Path, change: dict, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        Settings(data_dir=tmp_path, **{**PROD, **change})


def test_environment_variables(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("PNEUMARM_MODE", "production")
    monkeypatch.setenv("PNEUMARM_SECRET_KEY", STRONG)
    monkeypatch.setenv("PNEUMARM_ALLOWED_HOSTS", "a.example, b.example")
    monkeypatch.setenv("PNEUMARM_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("PNEUMARM_DATABASE_URL", "postgresql+psycopg://u@db/pneumarm")
    s = Settings()
    assert s.allowed_hosts == ["a.example", "b.example"]
    assert s.resolved_database_url == "postgresql+psycopg://u@db/pneumarm"
    monkeypatch.delenv("PNEUMARM_SECRET_KEY")
    with pytest.raises(ValueError, match="PNEUMARM_SECRET_KEY"):
        Settings()


def test_create_app_refuses_to_start_unsafe(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from backend.main import create_app

    monkeypatch.setenv("PNEUMARM_MODE", "production")
    monkeypatch.setenv("PNEUMARM_DATA_DIR", str(tmp_path))
    from backend.core import settings as settings_mod

    settings_mod.get_settings.cache_clear()
    try:
        with pytest.raises(ValueError, match="unsafe settings for mode='production'"):
            create_app()
    finally:
        settings_mod.get_settings.cache_clear()
