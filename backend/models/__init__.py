"""All tables. Importing this package registers every table on ``Base.metadata`` (Alembic's
``env.py`` and the tests rely on it)."""

from backend.models import (
    clinical,  # noqa: F401  (part B's tables register themselves)
    reports,  # noqa: F401  (issue 8: analyses, webhooks)
)
from backend.models.base import Base, TenantMixin, utcnow
from backend.models.core import (
    ApiKey,
    AuditLog,
    Clinic,
    LoginAttempt,
    LoginSession,
    Robot,
    User,
)

__all__ = [
    "ApiKey",
    "AuditLog",
    "Base",
    "Clinic",
    "LoginAttempt",
    "LoginSession",
    "Robot",
    "TenantMixin",
    "User",
    "utcnow",
]
