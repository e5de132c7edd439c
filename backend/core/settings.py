"""One settings object per process (env prefix ``PNEUMARM_``), validated at start.

Outside ``dev`` mode unsafe defaults are refused with :class:`UnsafeSettingsError`, naming every
offending setting: the secret key must be given and strong, cookies must be ``Secure``, and the
allowed hosts must be explicit. In dev mode a secret key is generated once and kept in
``<data_dir>/secret_key`` (mode 0600).
"""

from __future__ import annotations

import os
import secrets
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

WEAK_SECRETS = frozenset(
    {"secret", "changeme", "change-me", "password", "dev", "development", "test", "pneumarm"}
)
MIN_SECRET_LEN = 32


class UnsafeSettingsError(ValueError):
    """The settings are unsafe for the chosen mode; the message lists every problem."""


def _split_csv(value: Any) -> Any:
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    return value


CsvList = Annotated[list[str], NoDecode]


class Settings(BaseSettings):
    """The console server's settings. Every field can be set as ``PNEUMARM_<FIELD>``."""

    model_config = SettingsConfigDict(env_prefix="PNEUMARM_", extra="ignore")

    mode: Literal["dev", "production"] = "dev"
    data_dir: Path = Path("./var")
    database_url: str | None = Field(
        default=None, description="SQLAlchemy URL; default sqlite:///<data_dir>/pneumarm.db"
    )
    secret_key: SecretStr | None = None
    cookie_secure: bool | None = Field(default=None, description="default: true outside dev")
    session_cookie_samesite: Literal["lax", "strict"] = "lax"
    session_ttl_hours: float = Field(default=12.0, gt=0, le=24 * 30)
    allowed_hosts: CsvList = Field(default_factory=lambda: ["*"])
    allowed_origins: CsvList = Field(default_factory=list)
    max_body_bytes: int = Field(default=1024 * 1024, ge=1024)
    auto_migrate: bool = True
    log_level: str = "INFO"
    log_json: bool = False
    # login throttling: per account (lockout) and per client IP (requests per minute)
    login_max_failures: int = Field(default=5, ge=1)
    login_lockout_minutes: float = Field(default=15.0, gt=0)
    login_ip_per_minute: int = Field(default=30, ge=1)
    # argon2id cost (OWASP minimum: m=19 MiB, t=2); tests lower it in dev mode only
    argon2_time_cost: int = Field(default=3, ge=1)
    argon2_memory_kib: int = Field(default=65536, ge=8)
    argon2_parallelism: int = Field(default=1, ge=1)
    redis_url: str | None = None
    worker_threads: int = Field(
        default=16, ge=1, le=200, description="Threads running sync endpoints (anyio limiter)"
    )
    static_dir: Path | None = Field(
        default=None, description="Built SPA to serve at / (default: frontend/dist if built)"
    )

    @field_validator("allowed_hosts", "allowed_origins", mode="before")
    @classmethod
    def _csv(cls, v: Any) -> Any:
        return _split_csv(v)

    @model_validator(mode="after")
    def _check_safety(self) -> Settings:
        if self.mode == "dev":
            return self
        problems: list[str] = []
        key = self.secret_key.get_secret_value() if self.secret_key else ""
        if not key:
            problems.append("PNEUMARM_SECRET_KEY is required outside dev mode")
        elif (
            len(key) < MIN_SECRET_LEN
            or key.lower() in WEAK_SECRETS
            or len(set(key)) < 10
        ):
            problems.append(
                f"PNEUMARM_SECRET_KEY is weak: use at least {MIN_SECRET_LEN} random characters"
                " (e.g. `python -c 'import secrets; print(secrets.token_urlsafe(48))'`)"
            )
        if self.cookie_secure is False:
            problems.append("PNEUMARM_COOKIE_SECURE must be true outside dev mode")
        if not self.allowed_hosts or "*" in self.allowed_hosts:
            problems.append(
                "PNEUMARM_ALLOWED_HOSTS must list the host names outside dev mode (no '*')"
            )
        if "*" in self.allowed_origins:
            problems.append("PNEUMARM_ALLOWED_ORIGINS must not contain '*' outside dev mode")
        if self.argon2_memory_kib < 19456 or self.argon2_time_cost < 2:
            problems.append(
                "argon2 cost below the OWASP minimum (memory >= 19456 KiB, time cost >= 2)"
            )
        if problems:
            raise UnsafeSettingsError(
                f"unsafe settings for mode={self.mode!r}: " + "; ".join(problems)
            )
        return self

    # --- derived values -------------------------------------------------------------------

    @property
    def is_dev(self) -> bool:
        return self.mode == "dev"

    @property
    def secure_cookies(self) -> bool:
        return (not self.is_dev) if self.cookie_secure is None else self.cookie_secure

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'pneumarm.db').resolve()}"

    def resolved_secret_key(self) -> str:
        """The secret key; in dev mode generated once into ``<data_dir>/secret_key``."""
        if self.secret_key is not None and self.secret_key.get_secret_value():
            return self.secret_key.get_secret_value()
        if not self.is_dev:  # unreachable: validated above
            raise UnsafeSettingsError("PNEUMARM_SECRET_KEY is required outside dev mode")
        path = self.data_dir / "secret_key"
        if not path.exists():
            self.data_dir.mkdir(parents=True, exist_ok=True)
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:  # another process created it first
                pass
            else:
                with os.fdopen(fd, "w") as fh:
                    fh.write(secrets.token_urlsafe(48))
        key = path.read_text().strip()
        self.secret_key = SecretStr(key)
        return key


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings (from the environment), validated once."""
    return Settings()
