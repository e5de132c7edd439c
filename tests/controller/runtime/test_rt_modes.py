"""Therapy modes as reference generators, without a plant: passive, path guidance
(active-constrained), active-assistive; the approach and the job reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.runtime.modes import (
    Approach,
    AssistiveMode,
    GuidanceMode,
    JobReference,
    ModeConfig,
    PassiveMode,
    Path,
    RefPoint,
    TherapyMode,
    approach_duration,
    make_mode,
)
from controller.runtime.testing import min_jerk_samples

D = math.radians
DT = 0.002
Q0 = (D(-30.0), D(30.0))
Q1 = (D(10.0), D(30.0))  # a 40 deg shoulder move


def path(T: float = 4.0, rate: float = 100.0) -> Path:
    s = min_jerk_samples(Q0, Q1, T, rate_hz=rate)
    return Path(s.t, s.q, s.qd, s.qdd)


def test_path_interpolation_and_clamping() -> None:
    p = path()
    r = RefPoint()
    p.at(2.0, r)
    np.testing.assert_allclose(r.q, np.mean([Q0, Q1], axis=0), atol=1e-9)  # min-jerk midpoint
    p.at(-1.0, r)
    np.testing.assert_allclose(r.q, Q0)
    p.at(99.0, r)
    np.testing.assert_allclose(r.q, Q1)
    assert r.s == p.duration
    p.at(2.0, r, rate=0.5)
    assert r.qd[0] == pytest.approx(0.5 * 1.875 * D(40.0) / 4.0, rel=1e-3)


def test_nonuniform_path_uses_search() -> None:
    t = np.array([0.0, 1.0, 3.0])
    q = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0]])
    p = Path(t, q, np.zeros((3, 2)), np.zeros((3, 2)))
    assert not p.uniform
    assert p.at(2.0, RefPoint()).q[0] == pytest.approx(2.0)


def test_projection_finds_the_nearest_point_in_the_window() -> None:
    p = path()
    q = np.array([D(-10.0), D(33.0)])  # off the path by 3 deg at the midpoint
    s, d = p.project(q, 0.0, p.duration)
    assert s == pytest.approx(2.0, abs=0.02)
    assert d == pytest.approx(D(3.0), rel=1e-3)
    s2, _ = p.project(q, 0.0, 1.0)  # the window caps the answer
    assert s2 <= 1.0


def test_passive_follows_time() -> None:
    m = PassiveMode(path(), stiffness=0.3)
    m.start(10.0, np.array(Q0))
    r = m.update(12.0, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(r.q, np.mean([Q0, Q1], axis=0), atol=1e-9)
    assert not r.done and r.stiffness == 0.3
    m.shift(1.0)  # a 1 s pause
    assert m.update(14.0, np.zeros(2), np.zeros(2)).s == pytest.approx(3.0)
    assert m.update(15.0, np.zeros(2), np.zeros(2)).done


def test_guidance_is_transparent_inside_the_tunnel_and_pulls_back_outside() -> None:
    cfg = ModeConfig(tunnel_width=D(5.0))
    g = GuidanceMode(path(), cfg)
    g.start(0.0, np.array(Q0))
    t = 0.0
    # the patient moves along the path with a 2 deg offset: reference = where the arm is
    for k in range(1, 500):
        t = k * DT
        s_true = 0.5 * t  # the patient moves at half the nominal speed, 2 deg off the path
        pt = path().at(s_true, RefPoint(), rate=0.5)
        q = pt.q + np.array([0.0, D(2.0)])
        r = g.update(t, q, pt.qd.copy())
        assert np.hypot(*(r.q - q)) <= cfg.drag_deadband + 1e-12  # dragged along, no pull
    assert g.s == pytest.approx(0.5 * t, abs=0.01)  # progress = the projection
    # the patient leaves the tunnel by 10 deg: the reference is the wall, 5 deg from the path
    base = path().at(g.s, RefPoint()).q.copy()
    q = base + np.array([0.0, D(10.0)])
    r = g.update(t + DT, q, np.zeros(2))
    assert np.hypot(*(r.q - base)) == pytest.approx(D(5.0), rel=0.05)
    # back inside: held where it re-entered; small moves within the deadband do not move it
    q_in = base + np.array([0.0, D(1.0)])
    r = g.update(t + 2 * DT, q_in, np.zeros(2))
    np.testing.assert_allclose(r.q, q_in)
    r = g.update(t + 3 * DT, q_in + np.array([0.0, D(1.0)]), np.zeros(2))
    np.testing.assert_allclose(r.q, q_in)
    q_mv = q_in + np.array([0.0, D(3.0)])  # pushed further: the reference is dragged
    r = g.update(t + 4 * DT, q_mv, np.zeros(2))
    np.testing.assert_allclose(r.q, q_mv - np.array([0.0, cfg.drag_deadband]))
    assert r.q[1] < q[1]  # pulled back towards the path, not past it
    assert not r.qd.any()


def test_guidance_progress_is_monotone_and_rate_limited() -> None:
    cfg = ModeConfig(max_progress_rate=2.0, window=4.0)
    g = GuidanceMode(path(), cfg)
    g.start(0.0, np.array(Q0))
    # the patient jumps to the end of the path at once: progress is capped at 2x nominal
    g.update(0.1, np.array(Q1), np.zeros(2))
    assert g.s == pytest.approx(0.2)
    # moving backwards does not reduce progress
    g.update(0.2, np.array(Q0), np.zeros(2))
    assert g.s == pytest.approx(0.2)
    for k in range(3, 40):
        r = g.update(0.1 * k, np.array(Q1), np.zeros(2))
    assert r.done and g.s == pytest.approx(4.0)


def test_assistive_assists_when_progress_stalls() -> None:
    cfg = ModeConfig(stall_timeout=1.0, assist_speed=0.5, assist_span=1.0, min_speed=0.0)
    a = AssistiveMode(path(), cfg, stiffness=0.2)
    a.start(0.0, np.array(Q0))
    q = np.array(Q0)
    t = 0.0
    for k in range(1, 600):  # the patient does not move
        t = k * DT
        r = a.update(t, q, np.zeros(2))
        if t < 1.0:
            assert not r.assisting and r.s == 0.0
    assert r.assisting
    s_start = r.s
    for k in range(600, 800):
        t = k * DT
        r = a.update(t, q, np.zeros(2))
    assert r.s > s_start  # the robot advances the reference by itself
    assert r.s == pytest.approx(s_start + 0.5 * (t - 1.198), abs=0.02)
    assert r.qd[0] > 0  # with the path's velocity, scaled by the assist speed
    # once assist_span of path time is covered the patient drives again
    for k in range(800, 2200):
        t = k * DT
        r = a.update(t, a.path.at(a.s, RefPoint()).q.copy(), np.zeros(2))
        if not r.assisting:
            break
    assert a.assist_from == 0.0  # assistance started where the patient had stalled
    assert not r.assisting and r.s >= a.assist_from + cfg.assist_span - 1e-6


def test_assistive_assists_when_behind_the_minimum_speed() -> None:
    cfg = ModeConfig(stall_timeout=100.0, min_speed=0.5, min_speed_grace=0.5)
    a = AssistiveMode(path(), cfg)
    a.start(0.0, np.array(Q0))
    p = path()
    for k in range(1, 2000):
        t = k * DT
        # the patient creeps along at 0.2 x nominal: progress but too slow
        r = a.update(t, p.at(0.2 * t, RefPoint()).q.copy(), np.zeros(2))
        if r.assisting:
            break
    assert r.assisting
    assert 0.5 * t - 0.5 == pytest.approx(0.2 * t, abs=0.05)  # at the minimum-speed line


def test_approach_is_min_jerk_from_where_the_arm_is() -> None:
    ap = Approach(np.array(Q1), 2.0)
    ap.start(5.0, np.array(Q0))
    r = ap.update(5.0, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(r.q, Q0)
    assert not r.qd.any()
    r = ap.update(6.0, np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(r.q, np.mean([Q0, Q1], axis=0))
    assert r.qd[0] == pytest.approx(1.875 * D(40.0) / 2.0)
    assert ap.update(7.0, np.zeros(2), np.zeros(2)).done


def test_approach_duration_respects_both_caps() -> None:
    T = approach_duration(np.array(Q0), np.array(Q1), D(60.0), 0.1, 0.435, 0.385)
    # hand-speed bound: 1.875 * (0.82 * 40 deg) / (0.8 * 0.1 m/s)
    assert pytest.approx(1.875 * 0.82 * D(40.0) / 0.08) == T
    assert approach_duration(np.array(Q0), np.array(Q0), 1.0, 1.0, 0.4, 0.4, 1.5) == 1.5


def test_job_reference_approach_then_mode() -> None:
    p = path()
    jr = JobReference(Approach(p.q[0], 1.0), make_mode(TherapyMode.PASSIVE, p))
    here = np.array([D(-40.0), D(20.0)])
    jr.start(0.0, here)
    r = jr.update(0.0, here, np.zeros(2))
    np.testing.assert_allclose(r.q, here)  # starts where the arm is: no jump
    assert jr.phase == "approach"
    jr.update(1.0, here, np.zeros(2))
    assert jr.phase == "job"
    r = jr.update(3.0, here, np.zeros(2))
    np.testing.assert_allclose(r.q, np.mean([Q0, Q1], axis=0), atol=1e-9)


def test_make_mode_and_config_validation() -> None:
    p = path()
    assert isinstance(make_mode("passive", p), PassiveMode)
    assert type(make_mode("active_constrained", p)) is GuidanceMode
    assert isinstance(make_mode("active_assistive", p), AssistiveMode)
    with pytest.raises(ValueError):
        make_mode("resistive", p)
    with pytest.raises(ValueError, match="tunnel_width"):
        ModeConfig(tunnel_width=-1.0)
