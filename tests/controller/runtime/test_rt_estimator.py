"""The alpha-beta estimator on a noisy, 12-bit-quantised potentiometer signal."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.runtime.estimator import AlphaBetaEstimator, EstimatorConfig

DT = 0.002
LSB = math.radians(340.0 / 4096.0)  # 12-bit ADC over the pot's 340 deg arc, ~0.083 deg


def quantised(q: np.ndarray, seed: int = 0, noise_lsb: float = 1.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.round((q + rng.normal(0.0, noise_lsb * LSB, q.shape)) / LSB) * LSB


def run(z: np.ndarray, cfg: EstimatorConfig | None = None) -> tuple[np.ndarray, np.ndarray]:
    est = AlphaBetaEstimator(cfg)
    qs, vs = np.empty_like(z), np.empty_like(z)
    for i, zi in enumerate(z):
        q, qd = est.update(zi, DT)
        qs[i], vs[i] = q, qd
    return qs, vs


def test_rate_from_a_noisy_quantised_sine_beats_raw_differentiation() -> None:
    t = np.arange(0.0, 10.0, DT)
    A, f = math.radians(40.0), 0.3  # a typical rehabilitation motion
    q = np.stack([A * np.sin(2 * np.pi * f * t), 0.5 * A * np.cos(2 * np.pi * f * t)], axis=1)
    qd = np.stack(
        [
            A * 2 * np.pi * f * np.cos(2 * np.pi * f * t),
            -0.5 * A * 2 * np.pi * f * np.sin(2 * np.pi * f * t),
        ],
        axis=1,
    )
    z = quantised(q)
    qh, vh = run(z)
    m = t > 1.0
    rms_v = math.degrees(float(np.sqrt(np.mean((vh - qd)[m] ** 2))))
    raw = np.diff(z, axis=0) / DT
    rms_raw = math.degrees(float(np.sqrt(np.mean((raw - qd[1:]) ** 2))))
    assert rms_v < 6.0  # deg/s (measured ~4)
    assert rms_raw > 8 * rms_v
    rms_q = math.degrees(float(np.sqrt(np.mean((qh - q)[m] ** 2))))
    assert rms_q < 0.15  # deg: no lag worth the name


def test_constant_velocity_has_no_steady_state_lag() -> None:
    t = np.arange(0.0, 3.0, DT)
    v = math.radians(30.0)
    q = np.stack([v * t, -v * t], axis=1)
    qh, vh = run(q)
    np.testing.assert_allclose(qh[-1], q[-1], atol=1e-6)
    np.testing.assert_allclose(vh[-1], [v, -v], rtol=1e-4)


def test_still_signal_gives_small_rate_noise() -> None:
    z = quantised(np.full((5000, 2), 0.3))
    _, vh = run(z)
    assert math.degrees(float(np.abs(vh[500:]).max())) < 5.0  # deg/s, far under any speed cap


def test_non_finite_samples_are_not_absorbed() -> None:
    est = AlphaBetaEstimator()
    est.update(np.array([0.1, 0.2]), DT)
    est.update(np.array([0.1, 0.2]), DT)
    q, qd = est.update(np.array([math.nan, 0.2]), DT)
    assert math.isfinite(q[0]) and math.isfinite(qd[0])
    assert est.rejected == 1
    # a bad first sample does not initialise the filter
    e2 = AlphaBetaEstimator()
    e2.update(np.array([math.inf, 0.0]), DT)
    assert not e2.initialised
    e2.update(np.array([0.5, 0.5]), DT)
    assert e2.initialised and e2.q[0] == 0.5


def test_gains_are_critically_damped() -> None:
    a, b = AlphaBetaEstimator(EstimatorConfig(8.0)).gains(DT)
    p = math.exp(-2 * math.pi * 8.0 * DT)
    assert a == pytest.approx(1 - p * p) and b == pytest.approx((1 - p) ** 2)
    with pytest.raises(ValueError, match="cutoff_hz"):
        EstimatorConfig(0.0)


def test_reset() -> None:
    est = AlphaBetaEstimator()
    est.reset(np.array([1.0, 2.0]), np.array([0.5, 0.0]))
    np.testing.assert_array_equal(est.q, [1.0, 2.0])
    np.testing.assert_array_equal(est.qd, [0.5, 0.0])
    est.reset(None)
    assert not est.initialised
