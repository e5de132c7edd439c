"""Demo data: ``seed(session, clinic_name="Demo Clinic")`` fills a clinic with an admin, a
therapist, a robot, exercises and five patients (realistic anthropometrics, ROM and diagnoses)
with a therapy plan, three past sessions each (telemetry, events, summaries) and assessments.

Idempotent: every object is looked up by a natural key first (user email, robot serial,
exercise name, patient identifier) and only what is missing is created, so running it again
changes nothing. Passwords are generated at creation and returned once (pass ``password`` to
choose one); existing users keep theirs. The caller commits (``pneumarm demo-seed`` does).

The patients are fictitious; their telemetry is :func:`backend.telemetry.synthetic
.synthetic_session` (a small circle inside each patient's range of motion).
"""

from __future__ import annotations

import datetime as dt
import re
import secrets
import uuid
from typing import Any

from argon2 import PasswordHasher
from sqlalchemy.orm import Session

from backend.assessments.repository import AssessmentRepository
from backend.core.repository import TenantRepository
from backend.exercises.repository import ExerciseRepository, ExerciseVersionRepository
from backend.models import Robot, User
from backend.models.base import utcnow
from backend.models.clinical import (
    Assessment,
    Exercise,
    ExerciseVersion,
    Patient,
    SessionEvent,
    TherapyPlan,
    TherapyPlanItem,
    TherapySession,
)
from backend.patients.repository import PatientRepository
from backend.plans.repository import PlanItemRepository, PlanRepository
from backend.sessions.repository import EventRepository, SessionRepository
from backend.telemetry.metrics import measured_rom
from backend.telemetry.service import load_block, store_batch, summarise_session
from backend.telemetry.synthetic import synthetic_session
from controller.model import units
from controller.trajectory.spec import ExerciseSpec

__all__ = ["DEMO_PATIENTS", "seed"]

TELEMETRY_SECONDS = 30.0
RATE_HZ = 500.0


class _Users(TenantRepository[User]):
    model = User


class _Robots(TenantRepository[Robot]):
    model = Robot


EXERCISES: list[dict[str, Any]] = [
    {
        "name": "Forward circle",
        "description": "Small circle in front of the trunk, counter-clockwise.",
        "mode": "passive",
        "controller": "paper-fuzzy",
        "spec": {
            "path": {"kind": "circle", "centre": [0.45, -0.25], "radius": 0.06},
            "timing": {"max_ee_speed": 0.05, "repetitions": 5, "rest": 2.0},
        },
    },
    {
        "name": "Reach forward",
        "description": "Straight reach forward and back.",
        "mode": "active-assistive",
        "controller": "fuzzy-pd",
        "spec": {
            "path": {"kind": "line", "start": [0.40, -0.32], "end": [0.55, -0.20]},
            "timing": {"max_ee_speed": 0.06, "repetitions": 8, "rest": 1.0},
        },
    },
    {
        "name": "Elbow flexion sweep",
        "description": "Elbow flexion and extension across 80 % of the patient's range.",
        "mode": "passive",
        "controller": "pid",
        "spec": {
            "path": {"kind": "adl", "preset": "elbow_flexion_sweep", "rom_fraction": 0.8},
            "timing": {"repetitions": 6, "rest": 1.5},
        },
    },
    {
        "name": "Hand to mouth",
        "description": "Activity of daily living: bring the hand towards the mouth.",
        "mode": "active-constrained",
        "controller": "paper-fuzzy",
        "spec": {
            "path": {"kind": "adl", "preset": "hand_to_mouth", "rom_fraction": 0.7},
            "timing": {"repetitions": 5, "rest": 2.0},
        },
    },
]

# Fictitious patients. Lengths: shoulder-elbow axis and elbow axis to grip centre (mm),
# consistent with Dempster/Winter segment fractions of the stated stature.
DEMO_PATIENTS: list[dict[str, Any]] = [
    {
        "identifier": "DEMO-0001", "given_name": "Giulia", "family_name": "Ferri",
        "birth_date": dt.date(1958, 3, 14), "sex": "female", "affected_side": "right",
        "diagnosis": "Ischaemic stroke, left MCA territory, 4 months post-onset",
        "body_mass": 64.0, "upper_arm_mm": 295.0, "forearm_mm": 330.0,
        "rom_deg": (-95.0, 40.0, 10.0, 125.0), "speed_mm_s": 80.0,
        "circle": ((0.45, -0.25), 0.06), "fma": (31, 36, 40), "mas_elbow": ("2", "1+", "1+"),
    },
    {
        "identifier": "DEMO-0002", "given_name": "Marco", "family_name": "Bellini",
        "birth_date": dt.date(1949, 11, 2), "sex": "male", "affected_side": "left",
        "diagnosis": "Haemorrhagic stroke, right basal ganglia, 9 months post-onset",
        "body_mass": 82.0, "upper_arm_mm": 335.0, "forearm_mm": 370.0,
        "rom_deg": (-100.0, 30.0, 15.0, 120.0), "speed_mm_s": 60.0,
        "circle": ((0.42, -0.30), 0.07), "fma": (22, 24, 27), "mas_elbow": ("2", "2", "1+"),
    },
    {
        "identifier": "DEMO-0003", "given_name": "Anna", "family_name": "Conti",
        "birth_date": dt.date(1971, 6, 30), "sex": "female", "affected_side": "right",
        "diagnosis": "Traumatic brain injury, 6 months; right hemiparesis",
        "body_mass": 58.0, "upper_arm_mm": 285.0, "forearm_mm": 320.0,
        "rom_deg": (-105.0, 60.0, 5.0, 140.0), "speed_mm_s": 100.0,
        "circle": ((0.42, -0.30), 0.10), "fma": (44, 49, 52), "mas_elbow": ("1", "1", "0"),
    },
    {
        "identifier": "DEMO-0004", "given_name": "Paolo", "family_name": "Greco",
        "birth_date": dt.date(1963, 1, 21), "sex": "male", "affected_side": "left",
        "diagnosis": "Ischaemic stroke, right MCA territory, 2 months; hemiplegic shoulder pain",
        "body_mass": 90.0, "upper_arm_mm": 345.0, "forearm_mm": 380.0,
        "rom_deg": (-90.0, 10.0, 20.0, 110.0), "speed_mm_s": 50.0,
        "circle": ((0.50, -0.20), 0.06), "fma": (15, 17, 21), "mas_elbow": ("3", "2", "2"),
        "exercise": "Reach forward",  # the forward circle leaves his narrow shoulder range
    },
    {
        "identifier": "DEMO-0005", "given_name": "Elena", "family_name": "Russo",
        "birth_date": dt.date(1980, 9, 8), "sex": "female", "affected_side": "both",
        "diagnosis": "Multiple sclerosis, relapsing-remitting; bilateral upper-limb weakness",
        "body_mass": 61.0, "upper_arm_mm": 300.0, "forearm_mm": 335.0,
        "rom_deg": (-100.0, 50.0, 10.0, 135.0), "speed_mm_s": 70.0,
        "circle": ((0.40, -0.35), 0.06), "fma": (50, 51, 54), "mas_elbow": ("1", "1", "1"),
    },
]  # fmt: skip


def _slug(name: str) -> str:
    s = re.sub(r"[^a-z0-9]+", "-", name.lower()).strip("-")
    return s or "clinic"


def _password() -> str:
    return "demo-" + secrets.token_urlsafe(12)


def _default_hasher() -> PasswordHasher:
    from backend.core.security import make_password_hasher
    from backend.core.settings import Settings

    return make_password_hasher(Settings(mode="dev"))


def _user(
    db: Session,
    hasher: PasswordHasher,
    clinic_id: uuid.UUID,
    email: str,
    role: str,
    full_name: str,
    password: str | None,
) -> tuple[User, str | None]:
    from backend.users.schemas import UserCreate
    from backend.users.service import create_user

    found = db.scalars(_Users(db, clinic_id).select(User.email == email)).one_or_none()
    if found is not None:
        return found, None
    pw = password or _password()
    data = UserCreate(email=email, full_name=full_name, role=role, password=pw)  # type: ignore[arg-type]
    return create_user(db, hasher, clinic_id, data), pw


def _robot(db: Session, clinic_id: uuid.UUID, serial: str) -> tuple[Robot, str | None]:
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot

    found = db.scalars(_Robots(db, clinic_id).select(Robot.serial == serial)).one_or_none()
    if found is not None:
        return found, None
    return create_robot(db, clinic_id, RobotCreate(serial=serial, name="Demo Pneumarm"))


def _exercises(
    db: Session, clinic_id: uuid.UUID, author: uuid.UUID
) -> dict[str, tuple[Exercise, ExerciseVersion]]:
    repo = ExerciseRepository(db, clinic_id)
    vrepo = ExerciseVersionRepository(db, clinic_id)
    out: dict[str, tuple[Exercise, ExerciseVersion]] = {}
    for spec in EXERCISES:
        ex = db.scalars(repo.select(Exercise.name == spec["name"])).first()
        if ex is None:
            ex = repo.add(Exercise(name=spec["name"], current_version=1, created_by_id=author))
            vrepo.add(
                ExerciseVersion(
                    exercise_id=ex.id, version=1, name=spec["name"],
                    description=spec["description"],
                    spec=ExerciseSpec.model_validate(spec["spec"]).model_dump(mode="json"),
                    mode=spec["mode"], controller=spec["controller"], created_by_id=author,
                )
            )  # fmt: skip
        out[spec["name"]] = (ex, vrepo.get_version(ex.id, ex.current_version))
    return out


def _patient(db: Session, clinic_id: uuid.UUID, d: dict[str, Any], today: dt.date) -> Patient:
    smin, smax, emin, emax = d["rom_deg"]
    return PatientRepository(db, clinic_id).add(
        Patient(
            identifier=d["identifier"], given_name=d["given_name"], family_name=d["family_name"],
            birth_date=d["birth_date"], sex=d["sex"], affected_side=d["affected_side"],
            diagnosis=d["diagnosis"], body_mass=d["body_mass"],
            upper_arm_length=units.mm(d["upper_arm_mm"]),
            forearm_length=units.mm(d["forearm_mm"]),
            shoulder_min=units.deg(smin), shoulder_max=units.deg(smax),
            elbow_min=units.deg(emin), elbow_max=units.deg(emax),
            max_ee_speed=units.mm(d["speed_mm_s"]), consent_given=True,
            consent_date=today - dt.timedelta(days=30), consent_scope="treatment and research",
            notes="Demo patient (fictitious).",
        )
    )  # fmt: skip


def _event(
    db: Session, cid: uuid.UUID, s: TherapySession, at: dt.datetime, kind: str, priority: str,
    message: str, t: float | None = None, data: dict[str, Any] | None = None,
) -> None:  # fmt: skip
    EventRepository(db, cid).add(
        SessionEvent(session_id=s.id, at=at, t=t, kind=kind, priority=priority,
                     message=message, data=data, source="system")
    )  # fmt: skip


def _past_session(
    db: Session,
    cid: uuid.UUID,
    p: Patient,
    d: dict[str, Any],
    k: int,
    version: ExerciseVersion,
    plan: TherapyPlan,
    therapist: uuid.UUID,
    robot: uuid.UUID,
    start: dt.datetime,
) -> TherapySession:
    s = SessionRepository(db, cid).add(
        TherapySession(
            patient_id=p.id, therapist_id=therapist, robot_id=robot,
            exercise_version_id=version.id, plan_id=plan.id, status="running",
            scheduled_at=start, started_at=start, pain_before=[3, 2, 2][k], notes="",
        )
    )  # fmt: skip
    version.used_at = version.used_at or start
    _event(db, cid, s, start, "state_change", "info", "planned -> running",
           data={"from": "planned", "to": "running", "action": "start"})  # fmt: skip
    centre, radius = d["circle"]
    seed = int(d["identifier"][-4:]) * 10 + k
    block = synthetic_session(
        TELEMETRY_SECONDS, RATE_HZ, seed=seed, centre=centre, radius=radius,
        speed=min(0.05, units.mm(d["speed_mm_s"])), with_duties=False,
    )  # fmt: skip
    store_batch(db, s.id, block, clinic_id=cid)
    end = start + dt.timedelta(seconds=float(block.t[-1]) + 1.0)
    if k == 1:
        _event(db, cid, s, start + dt.timedelta(seconds=12), "limit_hit", "medium",
               "elbow reached the patient's range-of-motion limit", t=12.0,
               data={"joint": "elbow", "bound": "max"})  # fmt: skip
    if d["identifier"] == "DEMO-0004" and k == 2:
        _event(db, cid, s, end, "estop", "high", "patient reported shoulder pain", t=30.0)
        s.status, s.outcome = "stopped", "Stopped early: shoulder pain (VAS 6)."
        s.pain_after = 6
    else:
        s.status, s.outcome = "completed", "Completed all repetitions."
        s.pain_after = [2, 2, 1][k]
    _event(db, cid, s, end, "state_change", "info", f"running -> {s.status}",
           data={"from": "running", "to": s.status, "action": "estop" if s.status == "stopped"
                 else "complete"})  # fmt: skip
    _event(db, cid, s, end, "note", "info", "Tolerated well; keep the current speed.")
    s.ended_at = end
    s.summary = summarise_session(db, cid, s.id)
    return s


def _patient_history(
    db: Session,
    cid: uuid.UUID,
    p: Patient,
    d: dict[str, Any],
    exercises: dict[str, tuple[Exercise, ExerciseVersion]],
    therapist: uuid.UUID,
    robot: uuid.UUID,
    now: dt.datetime,
) -> int:
    today = now.date()
    plan = PlanRepository(db, cid).add(
        TherapyPlan(
            patient_id=p.id, name="Upper-limb robot therapy, 6 weeks",
            start_date=today - dt.timedelta(days=21), end_date=today + dt.timedelta(days=20),
            goals="Increase active shoulder flexion by 15 degrees; FMA-UE +5 points.",
            status="active", created_by_id=therapist,
        )
    )  # fmt: skip
    circle, reach = exercises["Forward circle"][0], exercises["Reach forward"][0]
    PlanItemRepository(db, cid).replace(
        plan.id,
        [
            TherapyPlanItem(exercise_id=circle.id, sessions_per_week=3, notes=""),
            TherapyPlanItem(exercise_id=reach.id, sessions_per_week=2, notes="after the circle"),
        ],
    )
    version = exercises[d.get("exercise", "Forward circle")][1]
    sessions = []
    for k, days_ago in enumerate((21, 14, 7)):
        start = (now - dt.timedelta(days=days_ago)).replace(hour=9, minute=30, second=0,
                                                            microsecond=0)  # fmt: skip
        s = _past_session(db, cid, p, d, k, version, plan, therapist, robot, start)
        sessions.append(s)
        a = Assessment(
            patient_id=p.id, session_id=s.id, assessor_id=therapist,
            assessed_at=s.ended_at or start, fma_ue_total=d["fma"][k],
            ashworth={"elbow": d["mas_elbow"][k], "shoulder": "1" if k == 0 else "0"},
            pain_before=s.pain_before, pain_after=s.pain_after,
            notes="Baseline." if k == 0 else "",
        )  # fmt: skip
        AssessmentRepository(db, cid).add(a)
    last = sessions[-1]
    rom = measured_rom(load_block(db, cid, last.id, ["q_shoulder", "q_elbow"]))
    if rom is not None:
        AssessmentRepository(db, cid).add(
            Assessment(patient_id=p.id, session_id=last.id, assessor_id=therapist,
                       assessed_at=last.ended_at or now, rom=rom,
                       notes="Robot-measured ROM of the last session (not applied).")
        )  # fmt: skip
    # one planned session for today
    SessionRepository(db, cid).add(
        TherapySession(patient_id=p.id, therapist_id=therapist, robot_id=robot,
                       exercise_version_id=version.id, plan_id=plan.id, status="planned",
                       scheduled_at=now.replace(hour=15, minute=0, second=0, microsecond=0))
    )  # fmt: skip
    return len(sessions) + 1


def seed(
    session: Session,
    clinic_name: str = "Demo Clinic",
    *,
    password: str | None = None,
    hasher: PasswordHasher | None = None,
) -> dict[str, Any]:
    """Create what is missing of the demo clinic; returns what was created and the logins
    (passwords only for users created now). Does not commit."""
    from backend.users.service import get_or_create_clinic

    db = session
    hasher = hasher or _default_hasher()
    now = utcnow()
    clinic = get_or_create_clinic(db, clinic_name)
    cid = clinic.id
    slug = _slug(clinic_name)
    admin, admin_pw = _user(db, hasher, cid, f"admin@{slug}.example", "admin",
                            "Demo Admin", password)  # fmt: skip
    therapist, ther_pw = _user(db, hasher, cid, f"therapist@{slug}.example", "therapist",
                               "Demo Therapist", password)  # fmt: skip
    robot, token = _robot(db, cid, f"PNEUMARM-{slug.upper()[:20]}-01")
    exercises = _exercises(db, cid, therapist.id)
    created_patients = 0
    created_sessions = 0
    prepo = PatientRepository(db, cid)
    for d in DEMO_PATIENTS:
        if prepo.identifier_taken(d["identifier"]):
            continue
        p = _patient(db, cid, d, now.date())
        created_patients += 1
        created_sessions += _patient_history(db, cid, p, d, exercises, therapist.id, robot.id, now)
    db.flush()
    result: dict[str, Any] = {
        "clinic": clinic.name,
        "clinic_id": str(cid),
        "admin": {"email": admin.email, "password": admin_pw},
        "therapist": {"email": therapist.email, "password": ther_pw},
        "robot": {"serial": robot.serial, "id": str(robot.id), "token": token},
        "patients_created": created_patients,
        "sessions_created": created_sessions,
    }
    if admin_pw is None or ther_pw is None:
        result["note"] = "existing users keep their passwords"
    return result
