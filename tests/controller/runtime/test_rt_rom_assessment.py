"""The ROM assessment mode (controller.runtime.modes.RomAssessmentMode) on the digital twin with
an active patient (voluntary torque towards an intended pose): the robot follows the patient
beyond the ROM recorded so far, the recorded envelope is what the patient did, the arm stays
inside the machine limits, the mode's envelope and speed caps, and the robot resists far less
than a position hold (the same patient, the same intent, a passive job)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from controller.control import BEST_CONTROLLER, make_controller
from controller.hardware.sim import SimHardware
from controller.model.params import default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.runtime.config import RuntimeConfig
from controller.runtime.job import Job
from controller.runtime.loop import Runtime
from controller.runtime.modes import (
    ROM_SPEED_FRACTION,
    ROM_WALL_MARGIN,
    RomAssessmentMode,
    TherapyMode,
    make_mode,
    rom_assessment_envelope,
)
from controller.runtime.safety import SafetyConfig
from controller.runtime.states import State
from controller.runtime.testing import min_jerk_samples

D = math.radians
MODEL = default_robot()
#: the ROM recorded so far (narrow: the assessment is there to find more)
RECORDED = PatientEnvelope(D(-40.0), D(0.0), D(20.0), D(60.0), 0.1)


def _lerp(a: tuple[float, float], b: tuple[float, float], f: float) -> tuple[float, float]:
    f = 0.5 - 0.5 * math.cos(math.pi * min(max(f, 0.0), 1.0))
    return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]))


def _run(mode: TherapyMode, seconds: float) -> dict[str, Any]:
    env = (
        rom_assessment_envelope(MODEL, RECORDED)
        if mode is TherapyMode.ROM_ASSESSMENT
        else PatientEnvelope.machine(MODEL)
    )
    hw = SimHardware(patient="active-80kg", seed=1)
    rec: list[tuple[str, np.ndarray]] = []
    rt = Runtime(
        hw,
        MODEL,
        lambda n, m, p: make_controller(n, m, p),
        config=RuntimeConfig(safety=SafetyConfig(heartbeat_timeout=None)),
        sink=lambda r: rec.append((r.phase, r.q.copy())),
    )
    assert rt.activate().accepted
    rt.run(duration=0.5)
    for k in range(1, 11):  # the patient takes over their arm's weight (no step of torque)
        hw.set_intent(hw.truth().q.copy(), effort=k / 10)
        rt.run(duration=0.1)
    rt.run(duration=1.5)
    q0 = (float(rt.estimator.q[0]), float(rt.estimator.q[1]))
    ref = min_jerk_samples(q0, (q0[0] + D(1.0), q0[1]), 1.0, hold=seconds)
    ack = rt.submit(
        Job(
            "rom",
            ref,
            BEST_CONTROLLER,
            env,
            mode=mode,
            profile=PatientProfile(80.0, 0.30, 0.345, env),
        )
    )
    assert ack.accepted, ack.message
    assert rt.command("arm").accepted and rt.command("start").accepted
    start = tuple(float(x) for x in hw.truth().q)
    a, b = (D(-62.0), D(35.0)), (D(5.0), D(95.0))  # below, then above the recorded ROM
    t_first: list[float] = []

    def intent(t: float) -> tuple[float, float]:
        if not t_first:
            t_first.append(t)
        x = t - t_first[0]
        return _lerp(start, a, x / 10.0) if x < 10.0 else _lerp(a, b, (x - 10.0) / 30.0)

    hw.set_intent(intent)
    true: list[np.ndarray] = []
    n0 = len(rec)
    while rt.state in (State.ARMED, State.RUNNING) and len(true) < (seconds + 5.0) / rt.dt:
        rt.tick(rt.t + rt.dt)
        true.append(hw.truth().q.copy())
    return {
        "rt": rt,
        "env": env,
        "true": np.array(true),
        "a": a,
        "b": b,
        "start": start,
        "measured": np.array([q for ph, q in rec[n0:] if ph == "job"]),
    }


def test_the_robot_follows_the_patient_beyond_the_recorded_rom_within_the_machine() -> None:
    out = _run(TherapyMode.ROM_ASSESSMENT, 44.0)
    rt, env, true, meas = out["rt"], out["env"], out["true"], out["measured"]
    # ran to the end, no protective stop
    assert rt.state is State.IDLE, [t.reason for t in rt.sm.history]
    assert all(
        t.reason == "" or "complete" in t.reason or "finished" in t.reason for t in rt.sm.history
    ), [t.reason for t in rt.sm.history]
    # never beyond the machine limits, nor the mode's envelope (machine less the margin) by
    # more than the supervisor's ROM stop margin
    assert (true >= MODEL.q_min).all() and (true <= MODEL.q_max).all()
    tol = SafetyConfig().rom_stop_margin
    assert (true >= env.q_min - tol).all() and (true <= env.q_max + tol).all()
    # the patient went beyond the recorded ROM on both sides of the shoulder and above the elbow
    lo, hi = true.min(axis=0), true.max(axis=0)
    assert lo[0] < RECORDED.shoulder_min - D(10.0)
    assert hi[0] > RECORDED.shoulder_max - D(20.0) and hi[1] > RECORDED.elbow_max + D(15.0)
    # low resistance: a large part of the intended envelope was reached (measured: about 70 %
    # of the shoulder's, 50 % of the elbow's; a position hold: under 10 %, see below), and the
    # robot never carried the arm past the intent
    a, b, s0 = out["a"], out["b"], out["start"]
    for j in (0, 1):
        want_lo, want_hi = min(s0[j], a[j], b[j]), max(s0[j], a[j], b[j])
        reached = hi[j] - lo[j]
        assert reached > 0.45 * (want_hi - want_lo), (j, math.degrees(reached))
        assert hi[j] < want_hi + D(2.0) and lo[j] > want_lo - D(2.0)
    # the envelope the console records from this telemetry (backend.assessments.rom: running
    # samples, 6 Hz low-pass, 0.5/99.5 percentiles) is what the patient did, within the twin's
    # potentiometer calibration errors (a few degrees of offset and gain)
    from backend.assessments.rom import rom_envelope
    from backend.telemetry.codec import SampleBlock

    n = meas.shape[0]
    block = SampleBlock(
        np.arange(n, dtype=np.int64),
        np.arange(n) * rt.dt,
        {"q_shoulder": meas[:, 0], "q_elbow": meas[:, 1]},
    )
    got = rom_envelope(block)
    assert got is not None
    mlo = np.array([got.shoulder_min, got.elbow_min])
    mhi = np.array([got.shoulder_max, got.elbow_max])
    np.testing.assert_allclose(mhi - mlo, hi - lo, rtol=0.1, atol=D(1.0))
    np.testing.assert_allclose(mlo, lo, atol=D(6.0))
    np.testing.assert_allclose(mhi, hi, atol=D(6.0))


def test_a_position_hold_resists_the_same_patient() -> None:
    """The contrast that makes the low resistance above meaningful: a passive job holding the
    start pose keeps the same patient's arm within a few degrees."""
    out = _run(TherapyMode.PASSIVE, 12.0)
    true = out["true"]
    assert (true.max(axis=0) - true.min(axis=0) < D(5.0)).all()


def test_rom_envelope_and_reference() -> None:
    env = rom_assessment_envelope(MODEL, RECORDED)
    np.testing.assert_allclose(env.q_min, MODEL.q_min + ROM_WALL_MARGIN)
    np.testing.assert_allclose(env.q_max, MODEL.q_max - ROM_WALL_MARGIN)
    assert env.max_ee_speed == pytest.approx(min(0.1, ROM_SPEED_FRACTION * MODEL.max_ee_speed))
    assert env.max_joint_speed == pytest.approx(ROM_SPEED_FRACTION * MODEL.max_joint_speed)
    slow = PatientEnvelope(D(-40.0), D(0.0), D(20.0), D(60.0), 0.01, D(5.0))
    assert rom_assessment_envelope(MODEL, slow).max_ee_speed == pytest.approx(0.01)
    assert rom_assessment_envelope(MODEL, slow).max_joint_speed == pytest.approx(D(5.0))
    ref = min_jerk_samples((0.0, 1.0), (0.1, 1.0), 1.0, hold=2.0)
    from controller.runtime.modes import Path

    path = Path(ref.t, ref.q, ref.qd, ref.qdd)
    with pytest.raises(ValueError, match="bounds"):
        make_mode(TherapyMode.ROM_ASSESSMENT, path)
    m = make_mode(TherapyMode.ROM_ASSESSMENT, path, bounds=(env.q_min, env.q_max))
    assert isinstance(m, RomAssessmentMode)
    m.start(10.0, np.array([-0.5, 1.0]))
    r = m.update(10.5, np.array([-0.5, 1.0]), np.array([0.2, -0.1]))
    # where the arm is, led by its velocity; no reference velocity, no co-contraction
    np.testing.assert_allclose(r.q, [-0.5 + m.lead * 0.2, 1.0 - m.lead * 0.1])
    assert not r.qd.any() and not r.qdd.any() and r.stiffness == 0.0 and not r.done
    # at the wall the reference stops there
    r = m.update(11.0, np.array([MODEL.q_max[0] + 0.1, 1.0]), np.zeros(2))
    assert r.q[0] == pytest.approx(env.q_max[0])
    assert m.update(10.0 + path.duration, np.array([-0.5, 1.0]), np.zeros(2)).done


def test_the_link_runs_a_rom_assessment_in_its_own_envelope() -> None:
    """A ``rom-assessment`` job from the console (the patient's recorded ROM in its envelope)
    is prepared with the mode's envelope: machine less the margin, lowered speed caps."""
    from controller.link.jobs import runtime_job
    from controller.protocol import Job as JobMsg

    msg = JobMsg.model_validate(
        {
            "id": 1,
            "job_id": "rom-1",
            "session_id": "s-1",
            "trajectory": {
                "path": {
                    "kind": "joint_step",
                    "start": [D(-30.0), D(40.0)],
                    "target": [D(-28.0), D(40.0)],
                    "hold": 30.0,
                }
            },
            "timing": {},
            "mode": "rom-assessment",
            "controller": BEST_CONTROLLER,
            "envelope": {
                "shoulder_min": RECORDED.shoulder_min,
                "shoulder_max": RECORDED.shoulder_max,
                "elbow_min": RECORDED.elbow_min,
                "elbow_max": RECORDED.elbow_max,
                "max_ee_speed": RECORDED.max_ee_speed,
            },
            "issued_at": 0.0,
            "expires_at": 0.0,
        }
    )
    pj = runtime_job(msg, MODEL, issued_at=0.0)
    assert pj.job.mode is TherapyMode.ROM_ASSESSMENT
    assert pj.job.envelope == rom_assessment_envelope(MODEL, RECORDED)
    assert pj.duration >= 30.0
