"""Clinical tables (issue 4, part B): patients, exercises (versioned), therapy plans, sessions,
session events, telemetry chunks and assessments.

Every row carries ``clinic_id`` (:class:`TenantMixin`); child rows repeat it so that every query
can be scoped by clinic without a join. Quantities are SI (kg, m, rad, m/s, s); the API converts
to mm and degrees at its edge (``controller.model.units``).
"""

from __future__ import annotations

import datetime as dt
import uuid
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    CheckConstraint,
    Date,
    Float,
    ForeignKey,
    Index,
    Integer,
    LargeBinary,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import Mapped, mapped_column

from backend.models.base import Base, TenantMixin, Timestamps, UUIDPk, utcnow

__all__ = [
    "AFFECTED_SIDES",
    "CONTROLLERS",
    "EVENT_KINDS",
    "EVENT_PRIORITIES",
    "EXERCISE_MODES",
    "SEXES",
    "Assessment",
    "Exercise",
    "ExerciseVersion",
    "Patient",
    "SessionEvent",
    "TelemetryChunk",
    "TherapyPlan",
    "TherapyPlanItem",
    "TherapySession",
]

# Nullable JSON columns store SQL NULL for None (not the JSON literal null).
NullableJSON = JSON(none_as_null=True)

SEXES = ("female", "male", "other", "unknown")  # FHIR administrative gender
AFFECTED_SIDES = ("left", "right", "both")
EXERCISE_MODES = ("passive", "active-constrained", "active-assistive", "rom-assessment")
CONTROLLERS = ("paper-fuzzy", "fuzzy-pd", "pid", "gpc")
PLAN_STATUSES = ("active", "completed", "cancelled")
EVENT_KINDS = ("stop", "estop", "limit_hit", "fault", "alarm", "note", "state_change")
EVENT_PRIORITIES = ("high", "medium", "low", "info")


class Patient(UUIDPk, Timestamps, TenantMixin, Base):
    """A patient of a clinic. ``identifier`` is the clinic's MRN (unique per clinic).

    ROM (rad, docs/conventions.md angles) lies inside the robot's machine limits; ``max_ee_speed``
    (m/s) at most the robot's. Lengths in m, mass in kg."""

    __tablename__ = "patients"
    __table_args__ = (
        UniqueConstraint("clinic_id", "identifier"),
        CheckConstraint("shoulder_min < shoulder_max", name="shoulder_rom"),
        CheckConstraint("elbow_min < elbow_max", name="elbow_rom"),
        Index("ix_patients_clinic_family", "clinic_id", "family_name"),
    )

    identifier: Mapped[str] = mapped_column(String(64))
    given_name: Mapped[str] = mapped_column(String(100))
    family_name: Mapped[str] = mapped_column(String(100))
    birth_date: Mapped[dt.date] = mapped_column(Date)
    sex: Mapped[str] = mapped_column(String(10))
    affected_side: Mapped[str] = mapped_column(String(10))
    diagnosis: Mapped[str] = mapped_column(String(500), default="")
    body_mass: Mapped[float] = mapped_column(Float)
    upper_arm_length: Mapped[float] = mapped_column(Float)
    forearm_length: Mapped[float] = mapped_column(Float)
    shoulder_min: Mapped[float] = mapped_column(Float)
    shoulder_max: Mapped[float] = mapped_column(Float)
    elbow_min: Mapped[float] = mapped_column(Float)
    elbow_max: Mapped[float] = mapped_column(Float)
    max_ee_speed: Mapped[float] = mapped_column(Float)
    consent_given: Mapped[bool] = mapped_column(default=False)
    consent_date: Mapped[dt.date | None] = mapped_column(Date, default=None)
    consent_scope: Mapped[str] = mapped_column(String(200), default="")
    notes: Mapped[str] = mapped_column(Text, default="")
    archived_at: Mapped[dt.datetime | None] = mapped_column(default=None)


class Exercise(UUIDPk, Timestamps, TenantMixin, Base):
    """A logical exercise; its content lives in immutable-once-used :class:`ExerciseVersion`s."""

    __tablename__ = "exercises"

    name: Mapped[str] = mapped_column(String(200))
    current_version: Mapped[int] = mapped_column(Integer, default=1)
    created_by_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), default=None
    )
    archived_at: Mapped[dt.datetime | None] = mapped_column(default=None)


class ExerciseVersion(UUIDPk, TenantMixin, Base):
    """One version of an exercise. ``spec`` is a ``controller.trajectory.ExerciseSpec`` as JSON
    (SI). Once a session references it (``used_at`` set) it never changes again."""

    __tablename__ = "exercise_versions"
    __table_args__ = (UniqueConstraint("exercise_id", "version"),)

    exercise_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("exercises.id", ondelete="CASCADE"), index=True
    )
    version: Mapped[int] = mapped_column(Integer)
    name: Mapped[str] = mapped_column(String(200))
    description: Mapped[str] = mapped_column(Text, default="")
    spec: Mapped[dict[str, Any]] = mapped_column(JSON)
    mode: Mapped[str] = mapped_column(String(30))
    controller: Mapped[str] = mapped_column(String(30))
    created_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    created_by_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), default=None
    )
    used_at: Mapped[dt.datetime | None] = mapped_column(default=None)


class TherapyPlan(UUIDPk, Timestamps, TenantMixin, Base):
    """A prescription over weeks for one patient."""

    __tablename__ = "therapy_plans"
    __table_args__ = (CheckConstraint("start_date <= end_date", name="dates"),)

    patient_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    name: Mapped[str] = mapped_column(String(200))
    start_date: Mapped[dt.date] = mapped_column(Date)
    end_date: Mapped[dt.date] = mapped_column(Date)
    goals: Mapped[str] = mapped_column(Text, default="")
    status: Mapped[str] = mapped_column(String(20), default="active")
    created_by_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), default=None
    )


class TherapyPlanItem(UUIDPk, TenantMixin, Base):
    """One prescribed exercise of a plan: ``sessions_per_week`` sessions of the exercise (its
    current version at session time)."""

    __tablename__ = "therapy_plan_items"
    __table_args__ = (UniqueConstraint("plan_id", "exercise_id"),)

    plan_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("therapy_plans.id", ondelete="CASCADE"), index=True
    )
    exercise_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("exercises.id", ondelete="RESTRICT"), index=True
    )
    position: Mapped[int] = mapped_column(Integer, default=0)
    sessions_per_week: Mapped[int] = mapped_column(Integer)
    notes: Mapped[str] = mapped_column(Text, default="")


class TherapySession(UUIDPk, Timestamps, TenantMixin, Base):
    """One therapy session on a robot (lifecycle in ``backend.sessions.state``)."""

    __tablename__ = "therapy_sessions"
    __table_args__ = (
        Index("ix_therapy_sessions_clinic_patient", "clinic_id", "patient_id"),
        Index("ix_therapy_sessions_clinic_status", "clinic_id", "status"),
        Index("ix_therapy_sessions_clinic_scheduled", "clinic_id", "scheduled_at"),
    )

    patient_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    therapist_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), default=None
    )
    robot_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("robots.id", ondelete="SET NULL"), default=None, index=True
    )
    exercise_version_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("exercise_versions.id", ondelete="RESTRICT"), index=True
    )
    plan_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("therapy_plans.id", ondelete="SET NULL"), default=None
    )
    status: Mapped[str] = mapped_column(String(20), default="planned")
    scheduled_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    started_at: Mapped[dt.datetime | None] = mapped_column(default=None)
    ended_at: Mapped[dt.datetime | None] = mapped_column(default=None)
    outcome: Mapped[str] = mapped_column(Text, default="")
    pain_before: Mapped[int | None] = mapped_column(Integer, default=None)
    pain_after: Mapped[int | None] = mapped_column(Integer, default=None)
    notes: Mapped[str] = mapped_column(Text, default="")
    summary: Mapped[dict[str, Any] | None] = mapped_column(NullableJSON, default=None)
    telemetry_samples: Mapped[int] = mapped_column(BigInteger, default=0)


class SessionEvent(UUIDPk, TenantMixin, Base):
    """Something that happened in a session: a state change, stop, e-stop, limit hit, fault,
    alarm or a therapist's note. ``t`` is seconds since the session start when known."""

    __tablename__ = "session_events"
    __table_args__ = (Index("ix_session_events_session_at", "session_id", "at"),)

    session_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("therapy_sessions.id", ondelete="CASCADE")
    )
    at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    t: Mapped[float | None] = mapped_column(Float, default=None)
    kind: Mapped[str] = mapped_column(String(20))
    priority: Mapped[str] = mapped_column(String(10), default="info")
    message: Mapped[str] = mapped_column(String(1000), default="")
    data: Mapped[dict[str, Any] | None] = mapped_column(NullableJSON, default=None)
    source: Mapped[str] = mapped_column(String(20), default="console")
    actor_id: Mapped[str | None] = mapped_column(String(64), default=None)


class TelemetryChunk(UUIDPk, TenantMixin, Base):
    """A run of consecutive samples of one session, encoded by ``backend.telemetry.codec``.

    Chunks of a session never overlap in ``seq``: ``[seq_start, seq_end]`` belongs to exactly
    one chunk. ``channels`` is the bit mask (1 << channel id) of the data channels present."""

    __tablename__ = "telemetry_chunks"
    __table_args__ = (
        UniqueConstraint("session_id", "seq_start"),
        Index("ix_telemetry_chunks_session_t", "session_id", "t_start"),
    )

    session_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("therapy_sessions.id", ondelete="CASCADE")
    )
    seq_start: Mapped[int] = mapped_column(BigInteger)
    seq_end: Mapped[int] = mapped_column(BigInteger)
    t_start: Mapped[float] = mapped_column(Float)
    t_end: Mapped[float] = mapped_column(Float)
    n: Mapped[int] = mapped_column(Integer)
    codec: Mapped[int] = mapped_column(Integer)
    channels: Mapped[int] = mapped_column(BigInteger)
    blob: Mapped[bytes] = mapped_column(LargeBinary)
    # per-bucket min/max for plotting (backend.telemetry.summary); None: stored before 0004
    summary: Mapped[bytes | None] = mapped_column(LargeBinary, default=None)


class Assessment(UUIDPk, Timestamps, TenantMixin, Base):
    """A clinical assessment of a patient; any of the instruments may be present:

    - FMA-UE motor score 0..66 (``fma_ue_items``: item -> 0|1|2, optional);
    - Modified Ashworth per joint (``ashworth``: joint -> "0"|"1"|"1+"|"2"|"3"|"4");
    - pain 0..10 before/after;
    - robot-measured ROM (``rom``: shoulder_min.. in rad), applied to the patient only by an
      explicit confirmation (``rom_applied_at``/``rom_applied_by_id``).
    """

    __tablename__ = "assessments"
    __table_args__ = (Index("ix_assessments_clinic_patient", "clinic_id", "patient_id"),)

    patient_id: Mapped[uuid.UUID] = mapped_column(
        ForeignKey("patients.id", ondelete="CASCADE"), index=True
    )
    session_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("therapy_sessions.id", ondelete="SET NULL"), default=None
    )
    assessor_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), default=None
    )
    assessed_at: Mapped[dt.datetime] = mapped_column(default=utcnow)
    fma_ue_total: Mapped[int | None] = mapped_column(Integer, default=None)
    fma_ue_items: Mapped[dict[str, int] | None] = mapped_column(NullableJSON, default=None)
    ashworth: Mapped[dict[str, str] | None] = mapped_column(NullableJSON, default=None)
    pain_before: Mapped[int | None] = mapped_column(Integer, default=None)
    pain_after: Mapped[int | None] = mapped_column(Integer, default=None)
    rom: Mapped[dict[str, float] | None] = mapped_column(NullableJSON, default=None)
    rom_applied_at: Mapped[dt.datetime | None] = mapped_column(default=None)
    rom_applied_by_id: Mapped[uuid.UUID | None] = mapped_column(
        ForeignKey("users.id", ondelete="SET NULL"), default=None
    )
    notes: Mapped[str] = mapped_column(Text, default="")
