"""A console's :class:`controller.protocol.Job` -> a runtime :class:`controller.runtime.job.Job`.

The controller trusts nothing it is sent: the trajectory arrives as a SPEC (the same
``controller.trajectory.ExerciseSpec`` the console stored), and is planned HERE, against this
robot's model and the patient's envelope in the message, then checked sample by sample
(:func:`controller.trajectory.check_feasibility`), and the runtime re-validates the sampled
reference once more when it is submitted (:func:`controller.runtime.job.validate_job`).

:func:`runtime_job` collects EVERY reason to refuse into one :class:`JobRejected`, never a
partial job. Feasibility kinds that make a job unsafe or impossible (:data:`BLOCKING`) refuse
it; acceleration, torque and singularity findings are returned as notes (the runtime's
supervisor still watches speed, tracking and limits every tick).

Units: SI throughout (rad, m, s, m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from pydantic import ValidationError

from controller.control.base import Controller
from controller.model.params import RobotModel
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.protocol import Job as JobMsg
from controller.runtime.config import ControllerFactory
from controller.runtime.job import Job, JobRejected
from controller.runtime.modes import TherapyMode, rom_assessment_envelope
from controller.trajectory import (
    ExerciseSpec,
    PathSpec,
    TimingSpec,
    TrajectoryError,
    check_feasibility,
    parse_path,
    plan,
)

__all__ = ["BLOCKING", "ControllerCache", "JobRejected", "PreparedJob", "runtime_job"]

#: Feasibility findings that refuse a job.
BLOCKING = frozenset(
    {"unreachable", "machine_limit", "rom_limit", "branch_flip", "speed", "geometry"}
)
#: Longest job accepted, s (the reference is sampled in memory).
MAX_DURATION = 4 * 3600.0


@dataclass(frozen=True, slots=True)
class PreparedJob:
    """The runtime job and what the planner noted (warnings, not refusals)."""

    job: Job
    session_id: str
    duration: float
    notes: list[str] = field(default_factory=list)


def _loc(exc: ValidationError) -> str:
    first = exc.errors()[0]
    loc = ".".join(str(p) for p in first["loc"]) or "<root>"
    return f"{loc}: {first['msg']}"


def _spec(traj: dict[str, Any], reasons: list[str]) -> PathSpec | ExerciseSpec | None:
    try:
        if "path" in traj:
            return ExerciseSpec.model_validate(traj)
        return parse_path(traj)
    except ValidationError as exc:
        reasons.append(f"trajectory spec invalid: {_loc(exc)}")
    except (TypeError, ValueError) as exc:
        reasons.append(f"trajectory spec invalid: {exc}")
    return None


def runtime_job(
    msg: JobMsg,
    model: RobotModel,
    *,
    issued_at: float | None,
    sample_rate: float = 100.0,
    feasibility_rate: float = 50.0,
) -> PreparedJob:
    """Plan and check ``msg`` for ``model``; raise :class:`JobRejected` with every reason.

    issued_at: when the console issued the job, in the RUNTIME's clock (s), for the runtime's
    staleness check. sample_rate: rate (Hz) of the sampled reference handed to the runtime
    (which interpolates between samples at its own rate). CPU-heavy (planning): call it off the
    event loop and off the control thread.
    """
    reasons: list[str] = []
    try:
        mode = TherapyMode(msg.mode.replace("-", "_"))
    except ValueError:
        reasons.append(f"unknown therapy mode {msg.mode!r}")
        mode = TherapyMode.PASSIVE
    e = msg.envelope
    env: PatientEnvelope | None = None
    try:
        env = PatientEnvelope(
            e.shoulder_min, e.shoulder_max, e.elbow_min, e.elbow_max, e.max_ee_speed
        )
    except ValueError as exc:
        reasons.append(f"patient envelope: {exc}")
    if env is not None:
        reasons += [f"patient envelope: {r}" for r in env.violations_vs_machine(model)]
    if env is not None and mode is TherapyMode.ROM_ASSESSMENT:  # docs/safety.md, ROM assessment
        env = rom_assessment_envelope(model, env)
    profile: PatientProfile | None = None
    if msg.patient is not None and env is not None:
        p = msg.patient
        profile = PatientProfile(p.body_mass, p.upper_arm_length, p.forearm_length, env)
    spec = _spec(msg.trajectory, reasons)
    timing: TimingSpec | None = None
    if msg.timing:
        try:
            timing = TimingSpec.model_validate(msg.timing)
        except ValidationError as exc:
            reasons.append(f"timing invalid: {_loc(exc)}")
    notes: list[str] = []
    duration = 0.0
    samples = None
    if spec is not None and env is not None and not reasons:
        try:
            planned = plan(spec, timing, model, env, profile)
        except TrajectoryError as exc:
            reasons.append(f"trajectory cannot be planned: {exc}")
        else:
            duration = float(planned.duration)
            if not (math.isfinite(duration) and 0.0 < duration <= MAX_DURATION):
                reasons.append(
                    f"planned duration {duration:.1f} s outside (0, {MAX_DURATION:.0f}] s"
                )
            else:
                report = check_feasibility(planned, model, env, profile, rate_hz=feasibility_rate)
                for v in report.violations:
                    (reasons if v.kind in BLOCKING else notes).append(f"{v.kind}: {v.message}")
                notes.extend(planned.notes)
                if not reasons:
                    samples = planned.sample(sample_rate)
    if reasons or samples is None or env is None:
        raise JobRejected(msg.job_id, reasons or ["the trajectory could not be planned"])
    job = Job(
        job_id=msg.job_id,
        reference=samples,
        controller=msg.controller,
        envelope=env,
        mode=mode,
        issued_at=issued_at,
        profile=profile,
    )
    return PreparedJob(job, msg.session_id, duration, notes)


class ControllerCache:
    """A controller factory that can build ahead of time.

    Some controllers take a second to build (fuzzy rule compilation). The runtime calls its
    factory inside :meth:`Runtime.submit`, under the lock the control loop ticks with; the
    agent calls :meth:`prepare` first, in a worker thread, and the runtime's call then takes
    the prepared instance (or builds one itself if the name or profile differ)."""

    def __init__(self, factory: ControllerFactory) -> None:
        self._factory = factory
        self._ready: tuple[str, PatientProfile | None, Controller] | None = None

    def prepare(self, name: str, model: RobotModel, profile: PatientProfile | None) -> None:
        """Build ``name`` now (exceptions propagate: an unknown name is the caller's reason)."""
        self._ready = (name, profile, self._factory(name, model, profile))

    def __call__(self, name: str, model: RobotModel, profile: PatientProfile | None) -> Controller:
        ready, self._ready = self._ready, None
        if ready is not None and ready[0] == name and ready[1] is profile:
            return ready[2]
        return self._factory(name, model, profile)
