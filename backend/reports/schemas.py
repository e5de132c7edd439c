"""Report API schemas. Reports are display units (deg, mm, mm/s, s); each metric says its
unit. Webhook endpoints: the secret appears only in the creation (and rotation) answer."""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from backend.assessments.schemas import AssessmentRead
from backend.core.schemas import InputSchema, ReadSchema, Text

__all__ = [
    "AnalysisRead",
    "DeliveryRead",
    "EndpointCreate",
    "EndpointCreated",
    "EndpointRead",
    "EndpointUpdate",
    "ProgressReport",
    "RomAssessmentIn",
    "RomAssessmentRead",
    "SessionReport",
    "StandardTestRead",
]

Event = Literal["session.completed", "report.ready"]
Url = Annotated[str, Field(min_length=8, max_length=2000, pattern=r"^https?://\S+$")]


class _Open(BaseModel):
    model_config = ConfigDict(extra="allow")


class PatientHeader(BaseModel):
    id: str
    identifier: str
    given_name: str
    family_name: str
    birth_date: str
    sex: str
    affected_side: str
    diagnosis: str


class MetricValue(BaseModel):
    key: str
    code: str = Field(description="Code in the local CodeSystem pneumarm-metrics")
    display: str
    unit: str = Field(description="Display unit (deg, mm, mm/s, s, 1)")
    value: float | None
    twin_only: bool = Field(description="From the digital twin's true angles: never clinical")


class RepetitionRead(BaseModel):
    index: int
    t_start_s: float
    t_end_s: float
    complete: bool
    metrics: dict[str, float | None]


class SessionReport(BaseModel):
    """A session's report: patient, session, metrics (display units), repetitions, events."""

    kind: Literal["session-report"]
    generated_at: str
    analysis_version: str | None
    patient: PatientHeader
    session: dict[str, Any]
    metrics: list[MetricValue]
    repetitions: list[RepetitionRead]
    events: dict[str, int]
    info: dict[str, Any]


class Trend(_Open):
    key: str
    display: str
    unit: str
    n: int
    first: float | None
    last: float | None
    change: float | None
    slope_per_week: float | None
    improving: bool | None
    points: list[dict[str, Any]]


class ProgressReport(BaseModel):
    """A patient's progress: metric trends, standard tests, clinical scales, adherence."""

    kind: Literal["progress-report"]
    generated_at: str
    analysis_version: str
    patient: PatientHeader
    period: dict[str, str | None]
    sessions: dict[str, Any]
    session_rows: list[dict[str, Any]]
    trends: list[Trend]
    standard_tests: list[dict[str, Any]]
    clinical: dict[str, Any]
    adherence: list[dict[str, Any]]
    units: dict[str, str]


class AnalysisRead(BaseModel):
    session_id: uuid.UUID
    analysis_version: str
    stored: bool = Field(description="False while the session is not finished (not stored)")
    result: dict[str, Any] = Field(description="SI values; keys of the metric registry")


class StandardTestRead(BaseModel):
    key: str
    name: str
    description: str
    mode: str
    spec_sha256: str
    exercise: dict[str, Any] = Field(description="A ready POST /api/v1/exercises body")


class RomAssessmentIn(InputSchema):
    notes: Text = ""


class RomEnvelopeRead(BaseModel):
    samples: int
    duration_s: float
    hull_deg: list[tuple[float, float]] = Field(
        description="Convex hull of the reached (shoulder, elbow) angles, deg"
    )


class RomAssessmentRead(BaseModel):
    assessment: AssessmentRead
    envelope: RomEnvelopeRead
    applied: bool = Field(description="Always false: confirm with POST /assessments/{id}/apply-rom")


class EndpointCreate(InputSchema):
    url: Url
    events: Annotated[list[Event], Field(min_length=1, max_length=2)]
    description: Annotated[Text, Field(max_length=500)] = ""
    active: bool = True


class EndpointUpdate(InputSchema):
    url: Url | None = None
    events: Annotated[list[Event], Field(min_length=1, max_length=2)] | None = None
    description: Annotated[Text, Field(max_length=500)] | None = None
    active: bool | None = None


class EndpointRead(ReadSchema):
    id: uuid.UUID
    url: str
    events: list[str]
    description: str
    active: bool
    created_at: dt.datetime
    updated_at: dt.datetime


class EndpointCreated(EndpointRead):
    secret: str = Field(description="Signing secret: shown only now; store it")


class DeliveryRead(ReadSchema):
    id: uuid.UUID
    endpoint_id: uuid.UUID
    event: str
    event_id: uuid.UUID
    status: Literal["pending", "delivered", "failed"]
    attempts: int
    created_at: dt.datetime
    next_attempt_at: dt.datetime | None
    last_attempt_at: dt.datetime | None
    last_status_code: int | None
    last_error: str
    delivered_at: dt.datetime | None
