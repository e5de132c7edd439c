"""Job validation against the machine and the patient's envelope; stale / duplicate ids."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from controller.model.params import default_robot
from controller.model.patient import PatientEnvelope
from controller.runtime.job import Job, JobBook, JobRejected, validate_job
from controller.runtime.modes import TherapyMode
from controller.runtime.testing import Samples, min_jerk_samples

D = math.radians
M = default_robot()
ENV = PatientEnvelope.machine(M)
Q0 = (D(-30.0), D(30.0))


def job(ref: object = None, **kw: object) -> Job:
    ref = ref if ref is not None else min_jerk_samples(Q0, (D(-20.0), D(40.0)), 4.0)
    kw.setdefault("envelope", ENV)
    return Job(str(kw.pop("job_id", "j")), ref, str(kw.pop("controller", "pid")), **kw)  # type: ignore[arg-type]


def reasons(j: Job, **kw: object) -> list[str]:
    with pytest.raises(JobRejected) as info:
        validate_job(j, M, **kw)  # type: ignore[arg-type]
    assert info.value.job_id == j.job_id
    return info.value.reasons


def test_a_good_job_validates_and_keeps_the_caps() -> None:
    vj = validate_job(job(), M, controllers={"pid"})
    assert vj.path.n == 401 and vj.path.duration == pytest.approx(4.0)
    assert vj.max_joint_speed == M.max_joint_speed and vj.max_ee_speed == M.max_ee_speed
    vj = validate_job(job(max_ee_speed=0.095, envelope=replace(ENV, max_ee_speed=0.099)), M)
    assert vj.max_ee_speed == 0.095  # the job's own cap, under the envelope's


def test_outside_the_patient_rom_is_rejected() -> None:
    env = replace(ENV, shoulder_max=D(-25.0))
    r = reasons(job(envelope=env))
    assert len(r) == 1 and "patient's ROM" in r[0] and "shoulder" in r[0]


def test_outside_the_machine_range_is_rejected() -> None:
    ref = min_jerk_samples((D(-30.0), D(5.0)), (D(-30.0), D(-5.0)), 4.0)  # elbow below 0
    r = reasons(job(ref))
    assert any("machine range" in x and "elbow" in x for x in r)
    r = reasons(job(min_jerk_samples(Q0, (D(-30), D(28)), 4.0)), machine_margin=D(29.0))
    assert any("machine range" in x for x in r)


def test_too_fast_is_rejected_in_joint_and_hand_space() -> None:
    r = reasons(job(min_jerk_samples(Q0, (D(30.0), D(30.0)), 1.0)))
    assert any("joint speed" in x for x in r) and any("hand speed" in x for x in r)
    # a planner that understates qd is caught by the finite-difference check
    s = min_jerk_samples(Q0, (D(30.0), D(30.0)), 1.0)
    r = reasons(job(Samples(s.t, s.q, np.zeros_like(s.qd), s.qdd)))
    assert any("joint speed" in x for x in r)


def test_every_reason_is_reported_and_nothing_is_partially_accepted() -> None:
    bad_env = replace(ENV, shoulder_min=D(-120.0))  # beyond the machine
    r = reasons(
        job(envelope=bad_env, stiffness=2.0, controller="nope", job_id=" "), controllers={"pid"}
    )
    joined = " | ".join(r)
    for part in ("job_id", "unknown controller", "stiffness", "patient envelope"):
        assert part in joined


def test_caps_above_the_envelope_are_rejected() -> None:
    r = reasons(job(max_ee_speed=0.2))
    assert any("max_ee_speed" in x for x in r)
    r = reasons(job(max_joint_speed=-1.0))
    assert any("positive" in x for x in r)
    r = reasons(job(envelope=replace(ENV, max_joint_speed=D(90.0))))
    assert any("max_joint_speed above the machine" in x for x in r)


@pytest.mark.parametrize(
    ("mutate", "expect"),
    [
        (lambda s: Samples(s.t[:1], s.q[:1], s.qd[:1], s.qdd[:1]), "N >= 2"),
        (lambda s: Samples(s.t, s.q[:, :1], s.qd, s.qdd), "shape"),
        (lambda s: Samples(s.t[::-1].copy(), s.q, s.qd, s.qdd), "strictly increasing"),
        (lambda s: Samples(s.t, np.where(s.q > 0, np.nan, s.q), s.qd, s.qdd), "non-finite"),
    ],
)
def test_malformed_samples(mutate: object, expect: str) -> None:
    s = min_jerk_samples(Q0, (D(-20.0), D(40.0)), 4.0)
    r = reasons(job(mutate(s)))  # type: ignore[operator]
    assert any(expect in x for x in r), r


def test_callable_reference() -> None:
    def f(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array([Q0[0] + 0.01 * t, Q0[1]]), np.array([0.01, 0.0]), np.zeros(2)

    vj = validate_job(job(f, duration=2.0), M, rate_hz=100.0)
    assert vj.path.n == 201 and vj.path.q[-1, 0] == pytest.approx(Q0[0] + 0.02)
    assert any("duration" in x for x in reasons(job(f)))

    def boom(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise RuntimeError("planner crashed")

    assert any("planner crashed" in x for x in reasons(job(boom, duration=1.0)))
    assert any("must be joint samples" in x for x in reasons(job(42)))


def test_modes_are_checked() -> None:
    validate_job(job(mode=TherapyMode.ACTIVE_ASSISTIVE), M)
    assert any("therapy mode" in x for x in reasons(job(mode="resistive")))


def test_job_book_duplicates_and_staleness() -> None:
    book = JobBook(max_age=30.0, max_skew=1.0, memory=2)
    assert book.check(job(job_id="a", issued_at=100.0), now=110.0) == []
    book.remember("a")
    assert "duplicate" in book.check(job(job_id="a"), now=110.0)[0]
    assert "stale" in book.check(job(job_id="b", issued_at=10.0), now=110.0)[0]
    assert "future" in book.check(job(job_id="b", issued_at=115.0), now=110.0)[0]
    assert "finite" in book.check(job(job_id="b", issued_at=math.nan), now=110.0)[0]
    book.remember("b")
    book.remember("c")  # memory 2: "a" is forgotten
    assert book.check(job(job_id="a"), now=0.0) == []
