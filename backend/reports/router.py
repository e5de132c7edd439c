"""Reports, exports and clinic interoperability (issue 8).

- ``GET /sessions/{id}/report.json|.html|.pdf``, ``GET /patients/{id}/report.json|.html|.pdf``
  (``date_from`` / ``date_to``), ``GET|POST /sessions/{id}/analysis|analyse``;
- ``GET /sessions/{id}/telemetry.csv|.parquet`` (streamed), ``GET /patients/{id}/fhir`` (FHIR
  R4B Bundle), ``GET /fhir/CodeSystem/pneumarm-metrics``, ``GET /reports/standard-tests``;
- ``POST /sessions/{id}/rom-assessment`` (proposes a ROM; ``POST /assessments/{id}/apply-rom``
  confirms it);
- ``/webhooks``: clinic admins' endpoints, their delivery log, ping, redelivery, secret rotation.

Everything is scoped by the caller's clinic (other clinics' ids answer 404) and every read of
patient data is audited.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import uuid
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Depends, FastAPI, Query, Request, Response, status
from fastapi.responses import HTMLResponse, JSONResponse, StreamingResponse

from backend.core.db import database_of, independent_session
from backend.core.deps import AdminUser, CurrentPrincipal, DbSession, require_scope
from backend.core.errors import ValidationProblem, problem_responses
from backend.core.pagination import Page, Pagination, sort_param
from backend.core.security import Principal
from backend.reports import interop, service
from backend.reports.analysis import ANALYSIS_VERSION
from backend.reports.analysis_queue import AnalysisQueue, shutdown_pool
from backend.reports.exports import (
    FilenameError,
    csv_stream,
    export_channels,
    parquet_stream,
    safe_filename,
)
from backend.reports.schemas import (
    AnalysisRead,
    DeliveryRead,
    EndpointCreate,
    EndpointCreated,
    EndpointRead,
    EndpointUpdate,
    ProgressReport,
    RomAssessmentIn,
    RomAssessmentRead,
    RomEnvelopeRead,
    SessionReport,
    StandardTestRead,
)
from backend.telemetry.channels import DATA_CHANNELS


@asynccontextmanager
async def _lifespan(app: FastAPI) -> AsyncIterator[None]:
    # session analyses computed in the background when a session ends (analysis_queue)
    queue = AnalysisQueue(app.state.db)
    await queue.start()
    app.state.analysis_queue = queue
    try:
        yield
    finally:
        await queue.stop()
        await asyncio.to_thread(shutdown_pool)


router = APIRouter(tags=["reports"], responses=problem_responses(401, 403, 422),
                   lifespan=_lifespan)
webhooks_router = APIRouter(prefix="/webhooks", tags=["webhooks"],
                            responses=problem_responses(401, 403, 422))

Reader = Annotated[Principal, Depends(require_scope("read:reports"))]
SessionWriter = Annotated[Principal, Depends(require_scope("write:sessions"))]
AssessmentWriter = Annotated[Principal, Depends(require_scope("write:assessments"))]
When = Annotated[dt.datetime | None, Query(description="ISO 8601 date or time (UTC if no zone)")]
PDF: dict[int | str, dict[str, Any]] = {
    200: {"content": {"application/pdf": {}}, "description": "PDF document"}}
HTML: dict[int | str, dict[str, Any]] = {
    200: {"content": {"text/html": {}}, "description": "Self-contained HTML document"}}
FILENAME = Annotated[str | None, Query(max_length=200, description="Download file name "
                                       "(letters, digits, _ . -; no path)")]


def _writer(request: Request) -> Callable[[], Any]:
    return lambda: independent_session(request)


def _utc(t: dt.datetime | None) -> dt.datetime | None:
    return t.replace(tzinfo=dt.UTC) if t is not None and t.tzinfo is None else t


def _period(date_from: dt.datetime | None, date_to: dt.datetime | None) -> tuple[Any, Any]:
    a, b = _utc(date_from), _utc(date_to)
    if a is not None and b is not None and b <= a:
        raise ValidationProblem("date_to must be after date_from", field="query.date_to")
    return a, b


def _attachment(name: str) -> dict[str, str]:
    return {"Content-Disposition": f'attachment; filename="{name}"'}


# --------------------------------------------------------------------------- session reports


def _session_report(request: Request, db: Any, p: Principal, sid: uuid.UUID, fmt: str,
                    plots: bool) -> tuple[dict[str, Any], list[tuple[str, bytes]]]:
    report, bundle = service.session_report(db, p, sid, request, _writer(request),
                                            with_block=plots, fmt=fmt)
    figs: list[tuple[str, bytes]] = []
    if plots and bundle.block is not None and bundle.result:
        from backend.reports.plots import session_figures

        figs = session_figures(bundle.block, bundle.result, service.model_for())
    return report, figs


@router.get("/sessions/{session_id}/report.json", response_model=SessionReport,
            summary="Session report (JSON, display units)", responses=problem_responses(404))
def session_report_json(request: Request, db: DbSession, principal: Reader,
                        session_id: uuid.UUID) -> Any:
    return _session_report(request, db, principal, session_id, "json", False)[0]


@router.get("/sessions/{session_id}/report.html", response_class=HTMLResponse,
            summary="Session report (HTML with plots)",
            responses={**problem_responses(404), **HTML})
def session_report_html(request: Request, db: DbSession, principal: Reader,
                        session_id: uuid.UUID) -> HTMLResponse:
    from backend.reports.render_html import session_html

    report, figs = _session_report(request, db, principal, session_id, "html", True)
    return HTMLResponse(session_html(report, figs))


@router.get("/sessions/{session_id}/report.pdf", response_class=Response,
            summary="Session report (PDF with plots)", responses={**problem_responses(404), **PDF})
def session_report_pdf(request: Request, db: DbSession, principal: Reader,
                       session_id: uuid.UUID) -> Response:
    from backend.reports.render_pdf import session_pdf

    report, figs = _session_report(request, db, principal, session_id, "pdf", True)
    return Response(session_pdf(report, figs), media_type="application/pdf",
                    headers=_attachment(f"session-{session_id}.pdf"))


@router.get("/sessions/{session_id}/analysis", response_model=AnalysisRead,
            summary="The session's analysis (SI, per repetition), current analysis version",
            responses=problem_responses(404))
def session_analysis(request: Request, db: DbSession, principal: Reader,
                     session_id: uuid.UUID) -> AnalysisRead:
    _, bundle = service.session_report(db, principal, session_id, request, _writer(request),
                                       fmt="analysis")
    return AnalysisRead(session_id=session_id, analysis_version=ANALYSIS_VERSION,
                        stored=bundle.session.status in service.FINISHED,
                        result=bundle.result or {})


@router.post("/sessions/{session_id}/analyse", response_model=AnalysisRead,
             summary="Analyse the session again with the current analysis version (stored)",
             responses=problem_responses(404))
def session_analyse(request: Request, db: DbSession, principal: SessionWriter,
                    session_id: uuid.UUID) -> AnalysisRead:
    result = service.ensure_analysis(db, principal.clinic_id, session_id, force=True)
    from backend.audit import record

    record(db, principal, "report.session.analyse", "session", session_id, request,
           {"analysis_version": ANALYSIS_VERSION})
    from backend.sessions.repository import SessionRepository

    s = SessionRepository(db, principal.clinic_id).get_or_404(session_id)
    return AnalysisRead(session_id=session_id, analysis_version=ANALYSIS_VERSION,
                        stored=s.status in service.FINISHED, result=result or {})


# --------------------------------------------------------------------------- progress reports


def _progress(request: Request, db: Any, p: Principal, pid: uuid.UUID, date_from: Any,
              date_to: Any, fmt: str) -> dict[str, Any]:
    a, b = _period(date_from, date_to)
    return service.progress_report(db, p, pid, request, _writer(request), a, b, fmt)


@router.get("/patients/{patient_id}/report.json", response_model=ProgressReport,
            summary="Patient progress report (JSON)", responses=problem_responses(404))
def patient_report_json(request: Request, db: DbSession, principal: Reader, patient_id: uuid.UUID,
                        date_from: When = None, date_to: When = None) -> Any:
    return _progress(request, db, principal, patient_id, date_from, date_to, "json")


@router.get("/patients/{patient_id}/report.html", response_class=HTMLResponse,
            summary="Patient progress report (HTML with plots)",
            responses={**problem_responses(404), **HTML})
def patient_report_html(request: Request, db: DbSession, principal: Reader,
                        patient_id: uuid.UUID, date_from: When = None,
                        date_to: When = None) -> HTMLResponse:
    from backend.reports.plots import progress_figures
    from backend.reports.render_html import progress_html

    report = _progress(request, db, principal, patient_id, date_from, date_to, "html")
    return HTMLResponse(progress_html(report, progress_figures(report)))


@router.get("/patients/{patient_id}/report.pdf", response_class=Response,
            summary="Patient progress report (PDF with plots)",
            responses={**problem_responses(404), **PDF})
def patient_report_pdf(request: Request, db: DbSession, principal: Reader, patient_id: uuid.UUID,
                       date_from: When = None, date_to: When = None) -> Response:
    from backend.reports.plots import progress_figures
    from backend.reports.render_pdf import progress_pdf

    report = _progress(request, db, principal, patient_id, date_from, date_to, "pdf")
    return Response(progress_pdf(report, progress_figures(report)), media_type="application/pdf",
                    headers=_attachment(f"progress-{patient_id}.pdf"))


# --------------------------------------------------------------------------- exports


def _export(request: Request, db: Any, p: Principal, sid: uuid.UUID, channels: str | None,
            filename: str | None, ext: str) -> tuple[list[Any], list[str], str]:
    from backend.audit import record
    from backend.reports.repository import chunk_index
    from backend.sessions.repository import SessionRepository

    try:
        name = safe_filename(filename, f"session-{sid}.{ext}", ext)
    except FilenameError as exc:
        raise ValidationProblem(f"filename: {exc}", field="query.filename") from None
    wanted = None
    if channels:
        wanted = channels.split(",")
        unknown = [c for c in wanted if c not in DATA_CHANNELS]
        if unknown:
            raise ValidationProblem(f"unknown channel(s): {', '.join(unknown)}",
                                    field="query.channels")
    SessionRepository(db, p.clinic_id).get_or_404(sid)
    index = chunk_index(db, p.clinic_id, sid)
    names = export_channels([m for _, m in index], wanted)
    record(db, p, "session.telemetry.export", "session", sid, request,
           {"format": ext, "channels": names, "chunks": len(index)})
    return index, names, name


Channels = Annotated[str | None, Query(max_length=1000, pattern=r"^[a-z0-9_]+(,[a-z0-9_]+)*$",
                                       description="Comma-separated channels (default: all)")]


@router.get("/sessions/{session_id}/telemetry.csv", response_class=StreamingResponse,
            summary="Telemetry export, CSV (streamed, SI units in the header)",
            responses={**problem_responses(404),
                       200: {"content": {"text/csv": {}}, "description": "CSV"}})
def telemetry_csv(request: Request, db: DbSession, principal: Reader, session_id: uuid.UUID,
                  channels: Channels = None, filename: FILENAME = None) -> StreamingResponse:
    index, names, name = _export(request, db, principal, session_id, channels, filename, "csv")
    return StreamingResponse(csv_stream(database_of(request), principal.clinic_id, index, names),
                             media_type="text/csv; charset=utf-8", headers=_attachment(name))


@router.get("/sessions/{session_id}/telemetry.parquet", response_class=StreamingResponse,
            summary="Telemetry export, Parquet (streamed row groups)",
            responses={**problem_responses(404),
                       200: {"content": {"application/vnd.apache.parquet": {}},
                             "description": "Parquet"}})
def telemetry_parquet(request: Request, db: DbSession, principal: Reader, session_id: uuid.UUID,
                      channels: Channels = None, filename: FILENAME = None) -> StreamingResponse:
    index, names, name = _export(request, db, principal, session_id, channels, filename,
                                 "parquet")
    return StreamingResponse(
        parquet_stream(database_of(request), principal.clinic_id, session_id, index, names),
        media_type="application/vnd.apache.parquet", headers=_attachment(name))


# --------------------------------------------------------------------------- FHIR, tests, ROM


@router.get("/patients/{patient_id}/fhir", summary="FHIR R4B Bundle of the patient's robot "
            "therapy (validated)", responses={**problem_responses(404, 500), 200: {
                "content": {"application/fhir+json": {}}, "description": "FHIR Bundle"}})
def patient_fhir(request: Request, db: DbSession, principal: Reader,
                 patient_id: uuid.UUID) -> JSONResponse:
    bundle = interop.fhir_export(db, principal, patient_id, request, _writer(request))
    return JSONResponse(bundle, media_type="application/fhir+json")


@router.get("/fhir/CodeSystem/pneumarm-metrics", summary="The local CodeSystem of robot metrics",
            responses={200: {"content": {"application/fhir+json": {}}}})
def metrics_code_system(principal: CurrentPrincipal) -> JSONResponse:
    from backend.reports.fhir import code_system

    return JSONResponse(code_system(), media_type="application/fhir+json")


@router.get("/reports/standard-tests", response_model=list[StandardTestRead],
            summary="Standard robot tests (fixed specification and analysis)")
def standard_tests(principal: CurrentPrincipal) -> list[StandardTestRead]:
    from backend.reports.standard_tests import STANDARD_TESTS

    return [StandardTestRead(key=t.key, name=t.name, description=t.description, mode=t.mode,
                             spec_sha256=t.hash, exercise=t.exercise_body())
            for t in STANDARD_TESTS]


@router.post("/sessions/{session_id}/rom-assessment", response_model=RomAssessmentRead,
             status_code=status.HTTP_201_CREATED,
             summary="Record the session's ROM envelope as an assessment (not yet applied)",
             responses=problem_responses(404, 409))
def rom_assessment(request: Request, db: DbSession, principal: AssessmentWriter,
                   session_id: uuid.UUID, body: RomAssessmentIn | None = None) -> RomAssessmentRead:
    from backend.assessments.schemas import AssessmentRead
    from controller.model import units

    a, env = interop.rom_assessment(db, principal, session_id, body.notes if body else "",
                                    request)
    hull = [(round(float(units.to_deg(x)), 3), round(float(units.to_deg(y)), 3))
            for x, y in env.hull]
    return RomAssessmentRead(assessment=AssessmentRead.of(a), applied=False,
                             envelope=RomEnvelopeRead(samples=env.samples,
                                                      duration_s=env.duration_s, hull_deg=hull))


# --------------------------------------------------------------------------- webhooks

DeliverySort = sort_param(["created_at", "status"], default="-created_at")
EndpointSort = sort_param(["created_at", "url"], default="created_at")


def _dev(request: Request) -> bool:
    return bool(request.app.state.settings.is_dev)


@webhooks_router.get("", response_model=Page[EndpointRead], summary="List webhook endpoints")
def list_endpoints(db: DbSession, admin: AdminUser, page: Pagination,
                   sort: EndpointSort) -> Page[EndpointRead]:
    from backend.reports.repository import EndpointRepository

    items, total = EndpointRepository(db, admin.clinic_id).list(page, sort)
    return Page.build(items, total, page, EndpointRead)


@webhooks_router.post("", response_model=EndpointCreated, status_code=status.HTTP_201_CREATED,
                      summary="Create a webhook endpoint (the signing secret is shown once)")
def create_endpoint(request: Request, db: DbSession, admin: AdminUser,
                    body: EndpointCreate) -> EndpointCreated:
    ep = interop.create_endpoint(db, admin, body.url, body.events, body.description, body.active,
                                 _dev(request), request)
    return EndpointCreated.model_validate(ep)


@webhooks_router.get("/{endpoint_id}", response_model=EndpointRead,
                     summary="Read a webhook endpoint", responses=problem_responses(404))
def get_endpoint(db: DbSession, admin: AdminUser, endpoint_id: uuid.UUID) -> EndpointRead:
    from backend.reports.repository import EndpointRepository

    ep = EndpointRepository(db, admin.clinic_id).get_or_404(endpoint_id)
    return EndpointRead.model_validate(ep)


@webhooks_router.patch("/{endpoint_id}", response_model=EndpointRead,
                       summary="Change a webhook endpoint", responses=problem_responses(404))
def update_endpoint(request: Request, db: DbSession, admin: AdminUser, endpoint_id: uuid.UUID,
                    body: EndpointUpdate) -> EndpointRead:
    changes = body.model_dump(exclude_unset=True)
    ep = interop.update_endpoint(db, admin, endpoint_id, changes, _dev(request), request)
    return EndpointRead.model_validate(ep)


@webhooks_router.post("/{endpoint_id}/rotate-secret", response_model=EndpointCreated,
                      summary="Replace the signing secret (the new one is shown once)",
                      responses=problem_responses(404))
def rotate_secret(request: Request, db: DbSession, admin: AdminUser,
                  endpoint_id: uuid.UUID) -> EndpointCreated:
    ep = interop.update_endpoint(db, admin, endpoint_id, {}, _dev(request), request, rotate=True)
    return EndpointCreated.model_validate(ep)


@webhooks_router.delete("/{endpoint_id}", status_code=status.HTTP_204_NO_CONTENT,
                        response_class=Response, summary="Delete a webhook endpoint",
                        responses=problem_responses(404))
def delete_endpoint(request: Request, db: DbSession, admin: AdminUser,
                    endpoint_id: uuid.UUID) -> Response:
    interop.delete_endpoint(db, admin, endpoint_id, request)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


@webhooks_router.post("/{endpoint_id}/ping", response_model=DeliveryRead,
                      status_code=status.HTTP_202_ACCEPTED,
                      summary="Queue a signed ping delivery", responses=problem_responses(404))
def ping(request: Request, db: DbSession, admin: AdminUser, endpoint_id: uuid.UUID) -> DeliveryRead:
    return DeliveryRead.model_validate(interop.ping_endpoint(db, admin, endpoint_id, request))


@webhooks_router.get("/{endpoint_id}/deliveries", response_model=Page[DeliveryRead],
                     summary="Delivery log of an endpoint", responses=problem_responses(404))
def deliveries(db: DbSession, admin: AdminUser, endpoint_id: uuid.UUID, page: Pagination,
               sort: DeliverySort,
               status: Literal["pending", "delivered", "failed"] | None = None,
               ) -> Page[DeliveryRead]:
    items, total = interop.list_deliveries(db, admin, endpoint_id, page, sort, status)
    return Page.build(items, total, page, DeliveryRead)


@webhooks_router.post("/{endpoint_id}/deliveries/{delivery_id}/redeliver",
                      response_model=DeliveryRead, status_code=status.HTTP_202_ACCEPTED,
                      summary="Send a delivery again now", responses=problem_responses(404))
def redeliver(request: Request, db: DbSession, admin: AdminUser, endpoint_id: uuid.UUID,
              delivery_id: uuid.UUID) -> DeliveryRead:
    return DeliveryRead.model_validate(
        interop.redeliver(db, admin, endpoint_id, delivery_id, request))
