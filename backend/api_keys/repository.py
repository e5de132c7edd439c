"""SQL for API keys."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from backend.core.repository import TenantRepository
from backend.models import ApiKey


class ApiKeyRepository(TenantRepository[ApiKey]):
    model = ApiKey
    not_found_name = "API key"
    sort_fields: ClassVar[Mapping[str, Any]] = {
        "name": ApiKey.name,
        "created_at": ApiKey.created_at,
    }
