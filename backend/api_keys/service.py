"""Creating and revoking API keys. No commits here."""

from __future__ import annotations

import secrets
import uuid

from fastapi import Request
from sqlalchemy.orm import Session

from backend import audit
from backend.api_keys.repository import ApiKeyRepository
from backend.auth.service import API_KEY_PREFIX
from backend.core.security import Principal, hash_token, new_token
from backend.models import ApiKey, utcnow


def create_api_key(
    db: Session,
    clinic_id: uuid.UUID,
    name: str,
    scopes: list[str],
    *,
    actor: Principal | None = None,
    request: Request | None = None,
) -> tuple[ApiKey, str]:
    """A new key for ``clinic_id``; returns the row and the full key (shown once)."""
    key_id = secrets.token_hex(8)
    secret = new_token(32)
    row = ApiKeyRepository(db, clinic_id).add(
        ApiKey(
            key_id=key_id,
            name=name,
            secret_hash=hash_token(secret),
            scopes=sorted(set(scopes)),
            created_by_id=actor.id if actor and actor.kind == "user" else None,
        )
    )
    audit.record(
        db, actor, "api_key.create", "api_key", row.id, request, {"scopes": row.scopes},
        clinic_id=clinic_id,
    )
    return row, f"{API_KEY_PREFIX}{key_id}_{secret}"


def revoke_api_key(
    db: Session, actor: Principal, key_pk: uuid.UUID, request: Request | None
) -> ApiKey:
    row = ApiKeyRepository(db, actor.clinic_id).get_or_404(key_pk)
    if row.revoked_at is None:
        row.revoked_at = utcnow()
        db.flush()
        audit.record(db, actor, "api_key.revoke", "api_key", row.id, request)
    return row
