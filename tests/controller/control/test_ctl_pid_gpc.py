"""PID anti-windup and saturation; GPC / RLS / ARX identification on known linear systems."""

from __future__ import annotations

import numpy as np
import pytest

from controller.control.base import ControlInput
from controller.control.gpc import Carima, GpcDesign, GpcJoint, Rls, fit_arx, step_response
from controller.control.pid import PidController, PidGains, PidState


def inp(q_ref: tuple[float, float], q: tuple[float, float], dt: float = 0.005) -> ControlInput:
    z = np.zeros(2)
    return ControlInput(0.0, dt, np.array(q_ref), z, z, np.array(q), z)


def test_pid_signs_positive_error_supplies_flexion() -> None:
    c = PidController(PidGains(5.0, 1.0, 0.1), PidGains(5.0, 1.0, 0.1))
    c.reset(np.zeros(2))
    u = c.update(inp((0.1, -0.1), (0.0, 0.0)))
    assert u[0] > 0 and u[1] < 0  # shoulder: flexion supplied, extension exhausted
    assert u[2] < 0 and u[3] > 0  # elbow negative error: the opposite
    assert u[0] == -u[1] and u[2] == -u[3]


def test_pid_saturates_and_does_not_wind_up() -> None:
    g = PidGains(kp=10.0, ki=20.0, kd=0.0, t_t=0.05, i_max=5.0)
    s = PidState(g)
    s.reset(0.0)
    # long saturation with a large error
    for _ in range(2000):
        v = s.step(1.0, 0.0, 0.0, 0.005)
        assert -1.0 <= v <= 1.0
    # back-calculation keeps the integrator near the level where the output just saturates
    assert s.i < 1.0 + 0.5
    # after the error reverses, the output leaves saturation within a few ticks
    ticks = 0
    while s.step(-0.05, 0.0, 0.0, 0.005) > 0.0:
        ticks += 1
        assert ticks < 100
    # compare: without anti-windup (huge t_t) the integrator runs to its clamp
    s2 = PidState(PidGains(kp=10.0, ki=20.0, kd=0.0, t_t=1e9, i_max=5.0))
    s2.reset(0.0)
    for _ in range(2000):
        s2.step(1.0, 0.0, 0.0, 0.005)
    assert s2.i == pytest.approx(5.0)


def test_pid_derivative_on_measurement_ignores_setpoint_jumps() -> None:
    s = PidState(PidGains(kp=0.0, ki=0.0, kd=1.0, t_f=0.01))
    s.reset(0.0)
    assert s.step(1.0, 0.0, 0.0, 0.005) == 0.0  # setpoint jump: no derivative kick
    v = s.step(1.0, 0.01, 0.0, 0.005)  # measurement moves up -> negative derivative action
    assert v < 0.0


SYS = Carima(a=(-1.6, 0.64), b=(0.02, 0.015))  # stable, double pole at 0.8, dc gain 0.875


def simulate(model: Carima, u: np.ndarray, noise: float = 0.0, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    y = np.zeros(u.size)
    for t in range(u.size):
        acc = 0.0
        for i, a in enumerate(model.a, start=1):
            if t - i >= 0:
                acc -= a * y[t - i]
        for j, b in enumerate(model.b):
            if t - 1 - j >= 0:
                acc += b * u[t - 1 - j]
        y[t] = acc + noise * rng.standard_normal()
    return y


def test_step_response_matches_simulation_and_dc_gain() -> None:
    g = step_response(SYS, 200)
    y = simulate(SYS, np.ones(201))
    np.testing.assert_allclose(g, y[1:], atol=1e-12)
    assert g[-1] == pytest.approx(SYS.dc_gain, rel=1e-6)


def test_fit_arx_recovers_known_system_with_offset() -> None:
    rng = np.random.default_rng(3)
    u = np.repeat(rng.choice([-1.0, 1.0], 200), 5) + 3.0  # PRBS around an offset
    y = simulate(SYS, u) + 0.7  # output offset: the differenced fit must not care
    m = fit_arx(u, y, 2, 2)
    np.testing.assert_allclose(m.to_vector(), SYS.to_vector(), atol=1e-8)
    with pytest.raises(ValueError, match="exciting"):
        fit_arx(np.ones(100), np.ones(100), 2, 2)


def test_rls_converges_to_known_system() -> None:
    rng = np.random.default_rng(4)
    u = np.repeat(rng.choice([-1.0, 1.0], 400), 4)
    y = simulate(SYS, u, noise=1e-4, seed=5)
    rls = Rls(np.zeros(4), forgetting=1.0, p0=1e3)
    du, dy = np.diff(u), np.diff(y)
    for t in range(2, dy.size):
        phi = np.array([-dy[t - 1], -dy[t - 2], du[t - 1], du[t - 2]])
        rls.update(phi, dy[t])
    np.testing.assert_allclose(rls.theta, SYS.to_vector(), atol=0.02)


def test_gpc_tracks_setpoint_offset_free_on_its_model() -> None:
    g = GpcJoint(SYS, GpcDesign(n1=1, n2=20, nu=3, lam=1e-3, u_max=100.0))
    y_hist = [0.0, 0.0]
    u_hist = [0.0, 0.0]
    y = 0.0
    disturbance = 0.3  # constant input disturbance: integral action must remove its effect
    for _ in range(300):
        u = g.step(y, np.full(20, 1.0))
        u_hist.insert(0, u + disturbance)
        # y(t + 1) = -a1 y(t) - a2 y(t - 1) + b0 u(t) + b1 u(t - 1)
        y = -SYS.a[0] * y_hist[0] - SYS.a[1] * y_hist[1]
        y += SYS.b[0] * u_hist[0] + SYS.b[1] * u_hist[1]
        y_hist.insert(0, y)
    assert y == pytest.approx(1.0, abs=1e-4)


def test_gpc_output_clipped_and_no_windup() -> None:
    g = GpcJoint(SYS, GpcDesign(n2=20, nu=2, lam=1e-4, u_max=0.5))
    for _ in range(50):
        u = g.step(0.0, np.full(20, 10.0))  # unreachable target: saturates
        assert abs(u) <= 0.5
    # target drops below: the output must come off the limit on the next sample
    u = g.step(0.0, np.full(20, -1.0))
    assert u < 0.5
