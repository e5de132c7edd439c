"""Kineto-static model (paper eq. 2-3), torque envelope (Table 1) and muscle sizing (Table 2)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.kinematics import fk_batch, jacobian_batch
from controller.kinematics.statics import (
    actuator_torque_capacity,
    gravity_torques,
    joint_grid,
    joint_torques,
    muscle_requirements,
    torque_envelope,
)
from controller.model import default_robot
from controller.model.anthropometrics import arm_segments

M = default_robot()
L1, L2, G = M.l1, M.l2, M.g
DEG = math.pi / 180.0

# Paper, Table 1 (N m). The elbow minimum is printed as "9.02": a lost minus sign (a holding
# torque envelope over all force directions is symmetric in sign for the F term).
TABLE1 = {"shoulder_max": 32.37, "shoulder_min": -22.16, "elbow_max": 9.02, "elbow_min": -9.02}
# Paper, Table 2, one muscle: max force N and max contraction m.
TABLE2 = {"shoulder": (508.0, 0.110), "elbow": (142.0, 0.090)}


def paper_eq23(q1: float, q2: float, f: float, tf: float, t2_sign: float = -1.0) -> np.ndarray:
    """The paper's eq. 2-3 typed in literally, with its theta2 read as the forearm's absolute
    angle psi = q1 + q2, and its own (-) sign on F sin(theta_F) in T2 unless told otherwise."""
    m1, m2, mj2, mm = M.m1, M.m2, M.mj2, M.mh
    psi = q1 + q2
    c1, s1, cp, sp = math.cos(q1), math.sin(q1), math.cos(psi), math.sin(psi)
    t1 = (
        m1 * G * L1 / 2 * c1
        + mj2 * G * L1 * c1
        + m2 * G * (L1 * c1 + L2 / 2 * cp)
        + f * math.sin(tf) * (L1 * c1 + L2 * cp)
        - f * math.cos(tf) * (L1 * s1 + L2 * sp)
        + mm * G * (L1 * c1 + L2 * cp)
    )
    t2 = (
        m2 * G * L2 / 2 * cp
        + t2_sign * f * math.sin(tf) * L2 * cp
        - f * math.cos(tf) * L2 * sp
        + mm * G * L2 * cp
    )
    return np.array([t1, t2])


angles = st.floats(-math.pi, math.pi, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(angles, angles, st.floats(0, 50), st.floats(0, 2 * math.pi))
def test_matches_paper_eq2_exactly_and_eq3_up_to_its_sign_typo(
    q1: float, q2: float, f: float, tf: float
) -> None:
    tau = joint_torques(np.array([q1, q2]), M, f, tf)
    assert tau[0] == pytest.approx(paper_eq23(q1, q2, f, tf)[0], abs=1e-9)
    # Our T2 is J^T F, i.e. the paper's eq. 3 with +F sin(theta_F) L2 cos(psi).
    assert tau[1] == pytest.approx(paper_eq23(q1, q2, f, tf, t2_sign=+1.0)[1], abs=1e-9)


@settings(max_examples=200, deadline=None)
@given(angles, angles, st.floats(0, 50), st.floats(0, 2 * math.pi))
def test_is_gravity_plus_jacobian_transpose_times_force(
    q1: float, q2: float, f: float, tf: float
) -> None:
    q = np.array([q1, q2])
    force = f * np.array([math.cos(tf), math.sin(tf)])
    jac = jacobian_batch(q, L1, L2)
    expected = gravity_torques(q, M) + jac.T @ force
    assert np.allclose(joint_torques(q, M, f, tf), expected, rtol=0, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(angles, angles)
def test_gravity_torque_is_minus_the_potential_gradient(q1: float, q2: float) -> None:
    # V(q) = g * sum(m_i y_i): tau_hold = dV/dq (independent check of the signs and lever arms).
    arm = arm_segments(80.0, L1, L2)

    def potential(q: np.ndarray) -> float:
        e = fk_batch(np.array([q[0], 0.0]), L1, 0.0)  # elbow position
        u1 = np.array([math.cos(q[0]), math.sin(q[0])])
        u2 = np.array([math.cos(q[0] + q[1]), math.sin(q[0] + q[1])])
        ys = [
            (M.m1, L1 / 2 * u1[1]),
            (M.mj2, e[1]),
            (M.m2, e[1] + L2 / 2 * u2[1]),
            (M.mh, e[1] + L2 * u2[1]),
            (arm.upper_mass, arm.upper_com * u1[1]),
            (arm.fore_mass, e[1] + arm.fore_com * u2[1]),
        ]
        return G * sum(m * y for m, y in ys)

    q = np.array([q1, q2])
    h = 1e-6
    grad = [(potential(q + h * e) - potential(q - h * e)) / (2 * h) for e in np.eye(2)]
    assert np.allclose(gravity_torques(q, M, arm), grad, rtol=0, atol=1e-6)


def test_broadcasting_over_configurations_and_directions() -> None:
    q = np.array([[0.1, 0.2], [-1.0, 1.5], [0.5, 0.0]])
    dirs = np.linspace(0, 2 * math.pi, 7)
    tau = joint_torques(q[:, None, :], M, 20.0, dirs[None, :])
    assert tau.shape == (3, 7, 2)
    for i in range(3):
        for k in range(7):
            assert np.allclose(tau[i, k], joint_torques(q[i], M, 20.0, dirs[k]))
    with pytest.raises(ValueError, match="shape"):
        joint_torques(np.zeros(3), M)


def _brute_envelope(t2_sign: float, step_deg: float = 2.0) -> dict[str, float]:
    """Envelope on a grid with the paper's formula typed in (scalar, loop-free via numpy)."""
    g1 = np.deg2rad(np.arange(-110.0, 90.0 + 1e-9, step_deg))
    g2 = np.deg2rad(np.arange(0.0, 160.0 + 1e-9, step_deg))
    d = np.deg2rad(np.arange(0.0, 360.0, step_deg))
    q1, q2, tf = np.meshgrid(g1, g2, d, indexing="ij")
    psi = q1 + q2
    f = 20.0
    t1 = (
        (M.m1 * L1 / 2 + M.mj2 * L1 + (M.m2 + M.mh) * L1) * G * np.cos(q1)
        + (M.m2 * L2 / 2 + M.mh * L2) * G * np.cos(psi)
        + f * np.sin(tf) * (L1 * np.cos(q1) + L2 * np.cos(psi))
        - f * np.cos(tf) * (L1 * np.sin(q1) + L2 * np.sin(psi))
    )
    t2 = (
        (M.m2 * L2 / 2 + M.mh * L2) * G * np.cos(psi)
        + t2_sign * f * np.sin(tf) * L2 * np.cos(psi)
        - f * np.cos(tf) * L2 * np.sin(psi)
    )
    return {
        "shoulder_max": float(t1.max()),
        "shoulder_min": float(t1.min()),
        "elbow_max": float(t2.max()),
        "elbow_min": float(t2.min()),
    }


def test_envelope_does_not_depend_on_the_t2_sign_choice() -> None:
    """theta_F -> -theta_F maps one sign of the F sin(theta_F) term onto the other, and the
    direction grid 0..360 deg is symmetric under it, so the envelope is identical."""
    ours = _brute_envelope(+1.0)
    paper = _brute_envelope(-1.0)
    for k in ours:
        assert ours[k] == pytest.approx(paper[k], abs=1e-12)
    env = torque_envelope(M, joint_step=2 * DEG, dir_step=2 * DEG)
    for k in ours:
        assert getattr(env, k) == pytest.approx(ours[k], abs=1e-9)


def test_envelope_reproduces_table1() -> None:
    """1 deg grid in joints and force direction, F = 20 N (the design force).

    Ours: 32.78 / -22.00 / 8.93 / -8.93 N m vs Table 1 32.37 / -22.16 / 9.02 / (-)9.02:
    differences 1.3 %, 0.7 %, 1.0 %, 1.0 %. The residual is the paper's (unstated) grid or
    rounding of L or g; every value is within 1.3 %.
    """
    env = torque_envelope(M)
    assert env.force == 20.0
    ours = {
        "shoulder_max": env.shoulder_max,
        "shoulder_min": env.shoulder_min,
        "elbow_max": env.elbow_max,
        "elbow_min": env.elbow_min,
    }
    assert ours["shoulder_max"] == pytest.approx(32.78, abs=0.005)
    assert ours["shoulder_min"] == pytest.approx(-22.00, abs=0.005)
    assert ours["elbow_max"] == pytest.approx(8.93, abs=0.005)
    assert ours["elbow_min"] == pytest.approx(-8.93, abs=0.005)
    for k, ref in TABLE1.items():
        assert abs(ours[k] - ref) / abs(ref) < 0.013, k
    # Where they occur: shoulder max with the arm straight forward pushing up.
    assert (env.shoulder_max_at.q1, env.shoulder_max_at.q2) == (0.0, 0.0)
    assert env.shoulder_max_at.force_dir == pytest.approx(math.pi / 2)
    at = env.elbow_min_at
    tau = joint_torques(np.array([at.q1, at.q2]), M, 20.0, at.force_dir)
    assert tau[1] == pytest.approx(env.elbow_min, abs=1e-12)


def test_envelope_direction_trick_equals_enumerating_directions() -> None:
    # Coarse joint grid, 1 deg directions, enumerated explicitly.
    env = torque_envelope(M, joint_step=10 * DEG, dir_step=DEG)
    g1 = joint_grid(M.shoulder.lower, M.shoulder.upper, 10 * DEG)
    g2 = joint_grid(M.elbow.lower, M.elbow.upper, 10 * DEG)
    q = np.stack(np.meshgrid(g1, g2, indexing="ij"), axis=-1).reshape(-1, 1, 2)
    d = np.arange(360) * DEG
    tau = joint_torques(q, M, 20.0, d[None, :])
    assert env.shoulder_max == pytest.approx(tau[..., 0].max(), abs=1e-12)
    assert env.shoulder_min == pytest.approx(tau[..., 0].min(), abs=1e-12)
    assert env.elbow_max == pytest.approx(tau[..., 1].max(), abs=1e-12)
    assert env.elbow_min == pytest.approx(tau[..., 1].min(), abs=1e-12)


def test_muscle_requirements_reproduce_table2() -> None:
    """Required force per muscle = max|T| / (2 r), stroke = range * r, r = 31.83 mm.

    From our envelope: shoulder 514.9 N (Table 2: 508 N, +1.4 %), elbow 140.2 N (142 N,
    -1.2 %); from the paper's own Table 1 torques 508.5 N and 141.7 N (so Table 2 is Table 1
    divided by 2 r). Strokes: 200 deg * r = 111.1 mm (110 mm, +1.0 %), 160 deg * r = 88.9 mm
    (90 mm, -1.2 %).
    """
    env = torque_envelope(M)
    req = muscle_requirements(M, env)
    r = M.pulley_radius
    for joint, (force, stroke) in TABLE2.items():
        assert req[joint]["required_force"] == pytest.approx(force, rel=0.02)
        assert req[joint]["required_stroke"] == pytest.approx(stroke, rel=0.02)
        assert req[joint]["rated_force"] == force
    assert 32.37 / (2 * r) == pytest.approx(508.5, abs=0.05)
    assert 9.02 / (2 * r) == pytest.approx(141.7, abs=0.05)
    assert req["shoulder"]["required_force"] == pytest.approx(514.87, abs=0.01)
    assert req["elbow"]["required_force"] == pytest.approx(140.24, abs=0.01)


def test_actuator_capacity() -> None:
    cap = actuator_torque_capacity(M)
    assert cap == pytest.approx([2 * 0.03183 * 508.0, 2 * 0.03183 * 142.0])
    # The rated muscles only just cover the envelope (design margin about -1 % / +1 %).
    env = torque_envelope(M)
    assert cap[0] / env.max_abs[0] == pytest.approx(0.987, abs=0.001)
    assert cap[1] / env.max_abs[1] == pytest.approx(1.013, abs=0.001)


def test_patient_arm_adds_the_segment_moments() -> None:
    arm = arm_segments(80.0, L1, L2)
    q = np.array([0.0, 0.0])  # arm straight forward: full lever arms
    extra = gravity_torques(q, M, arm) - gravity_torques(q, M)
    # plant-model.md 6.1, 80 kg: elbow 4.53 N m, shoulder (aligned) 16.2 N m.
    assert extra[1] == pytest.approx(4.53, abs=0.01)
    assert extra[0] == pytest.approx(16.2, abs=0.05)


def test_joint_grid_includes_both_limits() -> None:
    g = joint_grid(-110 * DEG, 90 * DEG, 5 * DEG)
    assert len(g) == 41 and g[0] == -110 * DEG and g[-1] == pytest.approx(90 * DEG)
    g = joint_grid(0.0, 1.0, 0.3)
    assert g.tolist() == pytest.approx([0.0, 0.3, 0.6, 0.9, 1.0])
    with pytest.raises(ValueError, match="step"):
        joint_grid(0.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="force"):
        torque_envelope(M, force=-1.0)
