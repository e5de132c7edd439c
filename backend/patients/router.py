"""``/api/v1/patients``: create, list (search, filter, sort, paginate), read, update, archive.

Lengths are mm, angles degrees and speeds mm/s at this edge (stored SI). Other clinics'
patients answer 404."""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, Request, Response, status
from pydantic import Field, TypeAdapter
from sqlalchemy import Connection

from backend.core.deps import DbSession, require_scope
from backend.core.errors import problem_responses
from backend.core.pagination import (
    DEFAULT_LIMIT,
    Limit,
    Offset,
    Page,
    PageParams,
    SortSpec,
    sort_field,
)
from backend.core.query import QueryModel, parse_query, query_openapi
from backend.core.readpath import ReadScope, read_access
from backend.core.security import Principal
from backend.patients import service
from backend.patients.repository import PatientRepository
from backend.patients.schemas import PatientCreate, PatientRead, PatientUpdate

router = APIRouter(
    prefix="/patients", tags=["patients"], responses=problem_responses(401, 403, 422)
)

Reader = Annotated[Principal, Depends(require_scope("read:patients"))]
ReadPatients = Annotated[ReadScope, Depends(read_access("read:patients"))]
Writer = Annotated[Principal, Depends(require_scope("write:patients"))]
PatientSortField = sort_field(
    ["name", "given_name", "identifier", "birth_date", "created_at", "updated_at"],
    default="name",
)


class PatientListQuery(QueryModel):
    """The query parameters of ``GET /patients`` (one validation: :mod:`backend.core.query`)."""

    q: Annotated[
        str | None, Field(max_length=100, description="Search in identifier, given and family name")
    ] = None
    identifier: Annotated[str | None, Field(max_length=64, description="Exact MRN")] = None
    affected_side: Literal["left", "right", "both"] | None = None
    sex: Literal["female", "male", "other", "unknown"] | None = None
    consent_given: bool | None = None
    include_archived: Annotated[bool, Field(description="Also list archived patients")] = False
    limit: Limit = DEFAULT_LIMIT
    offset: Offset = 0
    sort: PatientSortField = "name"


@router.get(
    "",
    response_model=Page[PatientRead],
    summary="List patients",
    openapi_extra=query_openapi(PatientListQuery),
)
async def list_patients(
    reader: ReadPatients,
    query: Annotated[PatientListQuery, Depends(parse_query(PatientListQuery))],
) -> Response:
    # the read path (backend.core.readpath): Core rows -> Page[PatientRead] JSON in one worker
    # thread hop; the same rows, body and audit entry as service.list_patients + Page.build
    clinic_id = reader.principal.clinic_id
    page = PageParams(limit=query.limit, offset=query.offset)
    sort = SortSpec.of(query.sort)

    def run(conn: Connection) -> bytes:
        rows, total = PatientRepository.page_rows(
            conn, clinic_id, page, sort, q=query.q, identifier=query.identifier,
            affected_side=query.affected_side, sex=query.sex, consent_given=query.consent_given,
            include_archived=query.include_archived,
        )  # fmt: skip
        ids = [str(r.id) for r in rows]
        reader.audit(
            "patient.list", "patient", None, {"count": len(ids), "total": total, "ids": ids}
        )
        return patient_page_json(rows, total, page)

    return await reader.respond(await reader.read(run))


_PATIENT: TypeAdapter[PatientRead] = TypeAdapter(PatientRead)
_ITEM_JSON: dict[tuple[Any, ...], bytes] = {}
_ITEM_JSON_MAX = 4096  # about 1 kB each; cleared when full (a bound, not an LRU)


def _item_json(row: Any) -> bytes:
    """One patient's JSON (as in the page), memoised by the row's values: the JSON is a pure
    function of them (unit conversions, then pydantic's dump), so a changed row is a new key
    and nothing stale is ever served; the query and the audit entry still run every request."""
    key = tuple(row)
    got = _ITEM_JSON.get(key)
    if got is None:
        if len(_ITEM_JSON) >= _ITEM_JSON_MAX:
            _ITEM_JSON.clear()
        got = _ITEM_JSON[key] = _PATIENT.dump_json(PatientRead.model_validate(row), by_alias=True)
    return got


def patient_page_json(items: Sequence[Any], total: int, page: PageParams) -> bytes:
    """The JSON body of ``GET /patients`` for ``items`` (rows of
    :meth:`PatientRepository.page_rows`), byte for byte what FastAPI dumps for the
    ``Page[PatientRead]`` response model (compact JSON: the page is its items' JSON joined)."""
    return b"".join(
        (b'{"items":[', b",".join(_item_json(r) for r in items),
         b'],"total":%d,"limit":%d,"offset":%d}' % (total, page.limit, page.offset))
    )  # fmt: skip


@router.post(
    "",
    response_model=PatientRead,
    status_code=status.HTTP_201_CREATED,
    summary="Create a patient",
    responses=problem_responses(409),
)
def create_patient(
    request: Request, db: DbSession, principal: Writer, body: PatientCreate
) -> PatientRead:
    return PatientRead.model_validate(service.create_patient(db, principal, body, request))


@router.get(
    "/{patient_id}",
    response_model=PatientRead,
    summary="Read a patient",
    responses=problem_responses(404),
)
def get_patient(
    request: Request, db: DbSession, principal: Reader, patient_id: uuid.UUID
) -> PatientRead:
    return PatientRead.model_validate(service.get_patient(db, principal, patient_id, request))


@router.patch(
    "/{patient_id}",
    response_model=PatientRead,
    summary="Update a patient (only the fields sent)",
    responses=problem_responses(404, 409),
)
def update_patient(
    request: Request, db: DbSession, principal: Writer, patient_id: uuid.UUID, body: PatientUpdate
) -> PatientRead:
    p = service.update_patient(db, principal, patient_id, body, request)
    return PatientRead.model_validate(p)


@router.delete(
    "/{patient_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    response_class=Response,
    summary="Archive a patient (the record and its history are kept)",
    responses=problem_responses(404),
)
def archive_patient(
    request: Request, db: DbSession, principal: Writer, patient_id: uuid.UUID
) -> Response:
    service.archive_patient(db, principal, patient_id, request)
    return Response(status_code=status.HTTP_204_NO_CONTENT)
