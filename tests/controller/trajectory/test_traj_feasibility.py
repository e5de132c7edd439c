"""Feasibility: every violating sample is reported, grouped into regions, with plain messages."""

from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from traj_strategies import any_path

from controller.kinematics.statics import actuator_torque_capacity, gravity_torques
from controller.model.anthropometrics import arm_segments
from controller.model.params import JointLimits, RobotModel, default_robot
from controller.model.patient import PatientEnvelope, PatientProfile
from controller.trajectory import (
    Adl,
    Circle,
    ExerciseSpec,
    FeasibilityReport,
    JointStep,
    Line,
    TimingSpec,
    TrajectoryError,
    check_feasibility,
    plan,
)
from controller.trajectory.spec import PathSpec

CIRCLE = Circle(centre=(0.45, 0.0), radius=0.15)  # the paper's 300 mm circle, mid-workspace
D = math.radians


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    out, start = [], None
    for i, m in enumerate(mask):
        if m and start is None:
            start = i
        if not m and start is not None:
            out.append((start, i - 1))
            start = None
    if start is not None:
        out.append((start, len(mask) - 1))
    return out


def test_paper_circle_is_feasible_on_the_machine(model: RobotModel) -> None:
    pl = plan(CIRCLE, TimingSpec(max_ee_speed=0.1), model)
    rep = check_feasibility(pl, model, PatientEnvelope.machine(model))
    assert rep.feasible, [v.message for v in rep.violations]
    assert rep.samples_checked == len(pl.sample(100.0))
    assert np.max(np.linalg.norm(pl.sample(100.0).pd, axis=1)) == pytest.approx(0.1)
    # With an average adult's arm on it, too.
    prof = PatientProfile(75.0, 0.30, 0.27, PatientEnvelope.machine(model))
    assert check_feasibility(pl, model, profile=prof).feasible
    # And it samples to finite joint references at any rate.
    for rate in (50.0, 100.0, 333.0, 1000.0):
        x = pl.sample(rate)
        assert np.all(np.isfinite(x.q)) and len(x) == math.floor(pl.duration * rate + 1e-9) + 1


def test_narrowed_envelope_flags_rom_on_exactly_the_samples(model: RobotModel) -> None:
    env = PatientEnvelope(D(-80), D(10), D(20), D(120), max_ee_speed=0.1)
    pl = plan(CIRCLE, TimingSpec(), model, env)
    rep = check_feasibility(pl, model, env)
    assert not rep.feasible
    assert {v.kind for v in rep.violations} == {"rom_limit"}
    x = pl.sample(100.0)
    brute = np.flatnonzero(x.q[:, 1] > D(120) + 1e-9)
    assert brute.size > 0
    assert rep.flagged("rom_limit", "elbow") == set(brute.tolist())
    (v,) = rep.violations
    assert v.joint == "elbow" and v.limit == pytest.approx(D(120))
    assert v.count == brute.size and v.sample_index == brute[0] and v.end_index == brute[-1]
    assert v.value == pytest.approx(np.max(x.q[:, 1])) and v.worst_index == np.argmax(x.q[:, 1])
    assert v.time == pytest.approx(x.t[brute[0]])
    assert "elbow" in v.message and "range of motion" in v.message and "120.0°" in v.message
    assert f"{math.degrees(v.value):.1f}°" in v.message and f"{v.time:.2f} s" in v.message


def test_every_distinct_region_is_reported(model: RobotModel) -> None:
    env = PatientEnvelope(D(-70), D(-35), D(20), D(130), max_ee_speed=0.1)
    two = Circle(centre=(0.45, 0.0), radius=0.15, turns=2.0)
    rep = check_feasibility(plan(two, TimingSpec(), model), model, env)
    x = plan(two, TimingSpec(), model).sample(100.0)
    for joint, i in (("shoulder", 0), ("elbow", 1)):
        for bound, mask in (
            ("upper", x.q[:, i] > env.q_max[i] + 1e-9),
            ("lower", x.q[:, i] < env.q_min[i] - 1e-9),
        ):
            got = [
                v
                for v in rep.of_kind("rom_limit", joint)
                if (v.value > v.limit) == (bound == "upper")
            ]
            assert [(v.sample_index, v.end_index) for v in got] == _runs(mask)
    # The circle goes twice through each region: entries come in pairs.
    assert len(rep.violations) % 2 == 0 and len(rep.violations) >= 4
    assert rep.violations == sorted(
        rep.violations, key=lambda v: (v.sample_index, v.kind, v.joint or "")
    )


envelopes = st.tuples(
    st.floats(D(-110), D(80)),
    st.floats(D(10), D(200)),
    st.floats(D(0), D(150)),
    st.floats(D(10), D(160)),
).map(lambda a: PatientEnvelope(a[0], min(a[0] + a[1], D(90)), a[2], min(a[2] + a[3], D(160)), 0.1))


@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
@given(any_path, envelopes, st.sampled_from([20.0, 100.0]))
def test_rom_flags_match_brute_force(path: PathSpec, env: PatientEnvelope, rate: float) -> None:
    model = default_robot()
    try:
        pl = plan(path, TimingSpec(), model)
    except TrajectoryError:
        assume(False)
        raise
    rep = check_feasibility(pl, model, env, rate_hz=rate)
    x = pl.sample(rate)
    assert rep.samples_checked == len(x)
    for i, joint in enumerate(("shoulder", "elbow")):
        hi = x.q[:, i] > env.q_max[i] + 1e-9
        lo = x.q[:, i] < env.q_min[i] - 1e-9
        assert rep.flagged("rom_limit", joint) == set(np.flatnonzero(hi | lo).tolist())
        assert len(rep.of_kind("rom_limit", joint)) == len(_runs(hi)) + len(_runs(lo))
        mhi = x.q[:, i] > model.q_max[i] + 1e-9
        mlo = x.q[:, i] < model.q_min[i] - 1e-9
        assert rep.flagged("machine_limit", joint) == set(np.flatnonzero(mhi | mlo).tolist())
    r = np.hypot(x.p[:, 0], x.p[:, 1])
    out = (r > model.l1 + model.l2 + 1e-9) | (r < abs(model.l1 - model.l2) - 1e-9)
    assert rep.flagged("unreachable") == set(np.flatnonzero(out).tolist())
    assert rep.feasible == (not rep.violations)
    json.loads(rep.model_dump_json())  # serialisable for the console


def test_unreachable_line(model: RobotModel) -> None:
    rep = check_feasibility(Line(start=(0.4, 0.0), end=(0.9, 0.0)), model)
    (v,) = rep.of_kind("unreachable")
    assert v.value == pytest.approx(0.9, abs=1e-3) and v.limit == pytest.approx(0.82)
    assert "reach" in v.message and "820 mm" in v.message
    # The arm is then straight: also near the straight-arm singularity.
    assert rep.of_kind("singularity")


def test_straight_arm_singularity_message(model: RobotModel) -> None:
    step = JointStep(start=(D(-60), D(40)), target=(D(-60), D(2)), hold=1.0)
    rep = check_feasibility(step, model)
    (v,) = rep.of_kind("singularity")
    assert "straight-arm singularity" in v.message and "5.0°" in v.message
    assert v.joint == "elbow" and v.value == pytest.approx(D(2))
    pl = plan(step, None, model)
    x = pl.sample(100.0)
    assert rep.flagged("singularity") == set(np.flatnonzero(np.abs(x.q[:, 1]) < D(5)).tolist())
    # A wider margin flags more samples; a manipulability threshold is an alternative.
    wide = check_feasibility(pl, model, singularity_margin=D(10))
    assert len(wide.flagged("singularity")) > len(rep.flagged("singularity"))
    manip = check_feasibility(pl, model, singularity_margin=0.0, min_manipulability=math.sin(D(10)))
    assert manip.flagged("singularity") == wide.flagged("singularity")


def test_torque_check_with_the_patient_arm(model: RobotModel) -> None:
    # Arm held straight forward: the largest gravity moment at the shoulder.
    step = JointStep(start=(D(-30), D(20)), target=(D(0), D(10)), hold=1.0)
    light = PatientProfile(50.0, 0.30, 0.27, PatientEnvelope.machine(model))
    heavy = PatientProfile(200.0, 0.36, 0.30, PatientEnvelope.machine(model))
    assert not check_feasibility(step, model, profile=light).of_kind("torque")
    rep = check_feasibility(step, model, profile=heavy)
    viol = rep.of_kind("torque", "shoulder")
    assert viol
    pl = plan(step, None, model, profile=heavy)
    x = pl.sample(100.0)
    arm = arm_segments(200.0, 0.36, 0.30)
    tau = np.abs(gravity_torques(x.q, model, arm))
    cap = actuator_torque_capacity(model)
    assert rep.flagged("torque", "shoulder") == set(
        np.flatnonzero(tau[:, 0] > cap[0] * 1.001).tolist()
    )
    assert "N·m" in viol[0].message and "shoulder" in viol[0].message
    assert viol[0].limit == pytest.approx(cap[0])


def test_speed_checked_against_a_stricter_patient(model: RobotModel) -> None:
    pl = plan(CIRCLE, TimingSpec(), model)  # planned at the robot's 0.1 m/s
    env = PatientEnvelope(D(-110), D(90), D(0), D(160), max_ee_speed=0.05, max_joint_speed=0.2)
    rep = check_feasibility(pl, model, env)
    hand = [v for v in rep.of_kind("speed") if v.joint is None]
    assert (
        hand
        and hand[0].limit == 0.05
        and "mm/s" in hand[0].message
        and "100 mm/s" in hand[0].message
    )
    x = pl.sample(100.0)
    assert rep.flagged("speed", None) >= set(
        np.flatnonzero(np.linalg.norm(x.pd, axis=1) > 0.05 * 1.001).tolist()
    )
    joints = {v.joint for v in rep.of_kind("speed") if v.joint is not None}
    assert joints  # 0.2 rad/s is below what the circle needs at 0.1 m/s
    # Re-planned for that patient, it passes.
    assert check_feasibility(plan(CIRCLE, TimingSpec(), model, env), model, env).feasible


def test_acceleration_checked_against_given_timing(model: RobotModel) -> None:
    pl = plan(CIRCLE, TimingSpec(max_ee_acceleration=1.0), model)
    assert check_feasibility(pl, model).feasible
    rep = check_feasibility(pl, model, timing=TimingSpec(max_ee_acceleration=0.2))
    acc = rep.of_kind("acceleration")
    assert acc and all(v.joint is None for v in acc) and "mm/s²" in acc[0].message
    assert {v.sample_index for v in acc} and len(acc) == 2  # speeding up and slowing down


def test_branch_flip_is_reported(model: RobotModel) -> None:
    # A variant whose elbow bends both ways: the far end of the line is reachable only with the
    # other elbow branch; the plan stays on its start branch and the check says so.
    both = dataclasses.replace(model, elbow=JointLimits("elbow", D(-160), D(160)))
    line = Line(start=(0.4, -0.4), end=(0.1, -0.6))
    pl = plan(line, TimingSpec(return_to_start=False), both)
    assert pl.branch == 1
    x = pl.sample(100.0)
    assert np.all(x.q[:, 1] >= 0.0)  # never flipped
    rep = check_feasibility(pl, both)
    (flip,) = rep.of_kind("branch_flip")
    assert "elbow bent the other way" in flip.message
    assert rep.flagged("branch_flip") == rep.flagged("machine_limit", "shoulder")


def test_unbuildable_spec_gives_a_geometry_violation(model: RobotModel) -> None:
    tiny = PatientEnvelope(D(-60), D(-59.99), D(40), D(40.01), max_ee_speed=0.1)
    ex = ExerciseSpec(path=Adl(preset="hand_to_mouth", rom_fraction=0.1))
    with pytest.raises(TrajectoryError, match="does not move"):
        plan(ex, None, model, tiny)
    rep = check_feasibility(ex, model, tiny)
    assert not rep.feasible and rep.violations[0].kind == "geometry"
    assert "cannot be built" in rep.violations[0].message
    assert isinstance(
        FeasibilityReport.model_validate_json(rep.model_dump_json()), FeasibilityReport
    )


def test_spec_input_is_planned_with_the_patient(model: RobotModel) -> None:
    env = PatientEnvelope(D(-80), D(10), D(20), D(120), max_ee_speed=0.05)
    rep_spec = check_feasibility(ExerciseSpec(path=CIRCLE), model, env)
    rep_plan = check_feasibility(plan(CIRCLE, None, model, env), model, env)
    assert rep_spec == rep_plan
    assert not rep_spec.of_kind("speed")  # planned at the patient's 0.05 m/s
