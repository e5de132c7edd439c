"""``/api/v1/api-keys``: the clinic's API client keys (admins only)."""

from __future__ import annotations

import uuid

from fastapi import APIRouter, Request

from backend.api_keys import service
from backend.api_keys.repository import ApiKeyRepository
from backend.api_keys.schemas import ApiKeyCreate, ApiKeyCreated, ApiKeyRead
from backend.core.deps import AdminUser, DbSession
from backend.core.errors import problem_responses
from backend.core.pagination import Page, Pagination, sort_param

router = APIRouter(
    prefix="/api-keys", tags=["api-keys"], responses=problem_responses(401, 403, 404, 422)
)
KeySort = sort_param(["name", "created_at"], default="-created_at")


@router.get("", response_model=Page[ApiKeyRead], summary="List API keys (admin)")
def list_keys(db: DbSession, admin: AdminUser, page: Pagination, sort: KeySort) -> Page[ApiKeyRead]:
    items, total = ApiKeyRepository(db, admin.clinic_id).list(page, sort)
    return Page.build(items, total, page, ApiKeyRead)


@router.post(
    "", response_model=ApiKeyCreated, status_code=201, summary="Create an API key (admin)"
)
def create_key(
    body: ApiKeyCreate, request: Request, db: DbSession, admin: AdminUser
) -> ApiKeyCreated:
    row, key = service.create_api_key(
        db, admin.clinic_id, body.name, body.scopes, actor=admin, request=request
    )
    return ApiKeyCreated.model_validate({**ApiKeyRead.model_validate(row).model_dump(), "key": key})


@router.get("/{key_id}", response_model=ApiKeyRead, summary="Get an API key (admin)")
def get_key(key_id: uuid.UUID, db: DbSession, admin: AdminUser) -> ApiKeyRead:
    return ApiKeyRead.model_validate(ApiKeyRepository(db, admin.clinic_id).get_or_404(key_id))


@router.delete("/{key_id}", response_model=ApiKeyRead, summary="Revoke an API key (admin)")
def revoke_key(key_id: uuid.UUID, request: Request, db: DbSession, admin: AdminUser) -> ApiKeyRead:
    return ApiKeyRead.model_validate(service.revoke_api_key(db, admin, key_id, request))
