"""FK / IK / Jacobian of the 2-link arm: property tests over the whole joint rectangle."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from controller.kinematics import (
    JointLimitError,
    KinematicsError,
    UnreachableError,
    fk,
    fk_batch,
    ik,
    ik_batch,
    ik_both,
    jacobian,
    jacobian_batch,
)
from controller.model import default_robot

M = default_robot()
L1, L2 = M.l1, M.l2

q1s = st.floats(M.shoulder.lower, M.shoulder.upper, allow_nan=False)
q2s = st.floats(M.elbow.lower, M.elbow.upper, allow_nan=False)
qs = st.tuples(q1s, q2s)


@settings(max_examples=400, deadline=None)
@given(qs)
def test_fk_of_ik_is_identity_over_the_workspace(q: tuple[float, float]) -> None:
    x, y = fk(q[0], q[1], L1, L2)
    s1, s2 = ik(x, y, M)
    assert M.shoulder.lower <= s1 <= M.shoulder.upper
    assert M.elbow.lower <= s2 <= M.elbow.upper
    x2, y2 = fk(s1, s2, L1, L2)
    assert math.hypot(x2 - x, y2 - y) < 1e-9


@settings(max_examples=300, deadline=None)
@given(qs)
def test_ik_recovers_the_joint_angles_away_from_the_straight_arm(q: tuple[float, float]) -> None:
    # FK is one-to-one on the rectangle, so IK must return the same q; near q2 = 0 the
    # problem is ill-conditioned (dq ~ sqrt(eps)), hence the margin.
    if q[1] < 1e-3:
        return
    s1, s2 = ik(*fk(q[0], q[1], L1, L2), M)
    assert abs(s1 - q[0]) < 1e-8
    assert abs(s2 - q[1]) < 1e-8


@settings(max_examples=100, deadline=None)
@given(st.lists(qs, min_size=1, max_size=50))
def test_scalar_and_batch_agree(qlist: list[tuple[float, float]]) -> None:
    q = np.array(qlist)
    p = fk_batch(q, L1, L2)
    for i, (a, b) in enumerate(qlist):
        assert np.allclose(p[i], fk(a, b, L1, L2), rtol=0, atol=1e-15)
    res = ik_batch(p, M)
    assert res.ok.all()
    for i in range(len(qlist)):
        s = ik(p[i, 0], p[i, 1], M)
        assert np.allclose(res.q[i], s, rtol=0, atol=1e-12)
    assert np.abs(fk_batch(res.q, L1, L2) - p).max() < 1e-9


def test_batch_reports_bad_targets_without_raising() -> None:
    p = np.array([[2.0, 0.0], [0.0, 0.0], [0.5, 0.2], [-0.3, -0.6], [np.nan, 0.1]])
    res = ik_batch(p, M)
    assert res.reachable.tolist() == [False, False, True, True, False]
    assert not res.ok[0] and not res.ok[1] and res.ok[2] and not res.ok[4]
    assert np.isnan(res.q[0]).all() and np.isnan(res.q[4]).all()
    assert res.branch[0] == 0 and res.branch[2] == 1


@settings(max_examples=200, deadline=None)
@given(qs)
def test_jacobian_matches_central_differences(q: tuple[float, float]) -> None:
    h = 1e-6
    jac = jacobian(q[0], q[1], L1, L2)
    num = np.empty((2, 2))
    for j in range(2):
        dq = np.zeros(2)
        dq[j] = h
        plus = np.array(fk(q[0] + dq[0], q[1] + dq[1], L1, L2))
        minus = np.array(fk(q[0] - dq[0], q[1] - dq[1], L1, L2))
        num[:, j] = (plus - minus) / (2 * h)
    assert np.allclose(jac, num, rtol=0, atol=1e-8)
    assert np.allclose(jacobian_batch(np.array([q]), L1, L2)[0], jac, rtol=0, atol=1e-15)
    assert math.isclose(np.linalg.det(jac), L1 * L2 * math.sin(q[1]), abs_tol=1e-12)


@pytest.mark.parametrize(
    ("x", "y", "side", "by"),
    [
        (L1 + L2 + 0.1, 0.0, "beyond", 0.1),
        (0.0, -(L1 + L2 + 0.25), "beyond", 0.25),
        (0.02, 0.0, "inner", (L1 - L2) - 0.02),
        (0.0, 0.0, "inner", L1 - L2),
    ],
)
def test_unreachable_targets_raise_with_the_distance_off(
    x: float, y: float, side: str, by: float
) -> None:
    with pytest.raises(UnreachableError) as ei:
        ik(x, y, M)
    err = ei.value
    assert isinstance(err, ValueError)
    assert err.by == pytest.approx(by, abs=1e-12)
    assert err.by > 0
    assert (side == "beyond") == (err.distance > err.r_max)
    with pytest.raises(UnreachableError):
        ik_both(x, y, L1, L2)


@pytest.mark.parametrize(
    ("q1_deg", "q2_deg", "joint", "bound", "excess_deg"),
    [
        (100.0, 30.0, "shoulder", "upper", 10.0),  # beyond 90 deg flexion
        (-125.0, 60.0, "shoulder", "lower", 15.0),  # beyond 110 deg extension
        (-150.0, 20.0, "shoulder", "lower", 40.0),
    ],
)
def test_out_of_limit_targets_name_the_joint_and_the_excess(
    q1_deg: float, q2_deg: float, joint: str, bound: str, excess_deg: float
) -> None:
    x, y = fk(math.radians(q1_deg), math.radians(q2_deg), L1, L2)
    with pytest.raises(JointLimitError) as ei:
        ik(x, y, M)
    err = ei.value
    assert err.joint == joint
    assert err.bound == bound
    assert math.degrees(err.by) == pytest.approx(excess_deg, abs=1e-9)
    assert joint in str(err)
    assert not ik_batch(np.array([[x, y]]), M).ok[0]


def test_out_of_limit_elbow_is_named() -> None:
    # A target needing q2 = 175 deg (beyond 160) with the shoulder in range: the other branch
    # (q2 = -175 deg) violates the elbow's lower limit even more, so the elbow is named.
    x, y = fk(math.radians(-30.0), math.radians(175.0), L1, L2)
    with pytest.raises(JointLimitError) as ei:
        ik(x, y, M)
    assert ei.value.joint == "elbow"
    assert ei.value.bound == "upper"
    assert math.degrees(ei.value.by) == pytest.approx(15.0, abs=1e-9)


def test_targets_at_the_limits_are_accepted() -> None:
    for q in [(M.shoulder.lower, 0.0), (M.shoulder.upper, M.elbow.upper), (0.0, 0.0)]:
        s = ik(*fk(q[0], q[1], L1, L2), M)
        assert M.shoulder.lower <= s[0] <= M.shoulder.upper
        assert M.elbow.lower <= s[1] <= M.elbow.upper
        assert np.allclose(fk(*s, L1, L2), fk(*q, L1, L2), atol=1e-12)


@pytest.mark.parametrize("target", [(math.nan, 0.3), (0.3, math.inf), (-math.inf, math.nan)])
def test_non_finite_targets_raise(target: tuple[float, float]) -> None:
    with pytest.raises(KinematicsError, match="finite"):
        ik(*target, M)


def test_fast_and_general_paths_agree() -> None:
    from controller.kinematics.planar import _ik_general

    rng = np.random.default_rng(1)
    q = np.column_stack(
        [
            rng.uniform(M.shoulder.lower, M.shoulder.upper, 500),
            rng.uniform(M.elbow.lower, M.elbow.upper, 500),
        ]
    )
    for x, y in fk_batch(q, L1, L2):
        assert np.allclose(ik(x, y, M), _ik_general(x, y, M), rtol=0, atol=1e-14)


def test_negative_elbow_branch_in_scalar_and_batch() -> None:
    """A build with the elbow bending the other way (-160..0 deg) must use the q2 <= 0 branch."""
    import dataclasses

    from controller.model import JointLimits

    mirrored = dataclasses.replace(M, elbow=JointLimits("elbow", math.radians(-160), 0.0))
    rng = np.random.default_rng(2)
    q = np.column_stack([rng.uniform(-1.5, 1.2, 300), rng.uniform(math.radians(-160), -1e-3, 300)])
    p = fk_batch(q, L1, L2)
    res = ik_batch(p, mirrored)
    assert res.ok.all() and (res.branch == -1).all()
    assert np.abs(res.q - q).max() < 1e-8
    for i in range(len(q)):
        assert np.allclose(ik(p[i, 0], p[i, 1], mirrored), res.q[i], rtol=0, atol=1e-12)
