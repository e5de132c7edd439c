"""Movement metrics: the published SPARC / DJ / LDLJ golden values, properties that follow
from the definitions (dimensionless: amplitude and time scaling), and known-answer checks of
the kinematic metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from backend.reports import metrics as m


def _bell() -> tuple[np.ndarray, float]:
    t = np.arange(-1.0, 1.0, 0.01)
    return np.exp(-5.0 * t * t), 100.0


def test_golden_values_from_the_reference_docstring() -> None:
    # siva82kb/SPARC smoothness.py: v = exp(-5 t^2), t in [-1, 1), fs = 100 (clinical.md 1.9)
    v, fs = _bell()
    assert round(m.sparc(v, fs, padlevel=4, fc=10.0, amp_th=0.05), 5) == -1.41403
    assert round(m.dimensionless_jerk(v, fs), 5) == -335.74684
    assert round(m.log_dimensionless_jerk(v, fs), 5) == -5.81636


def _min_jerk(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return 30 * s**2 * (1 - s) ** 2  # minimum-jerk speed profile


def test_smoother_profiles_score_higher() -> None:
    fs = 200.0
    one = _min_jerk(400)
    two = np.concatenate([_min_jerk(200), _min_jerk(200)])  # two submovements
    noisy = one + 0.05 * np.sin(2 * np.pi * 7.0 * np.arange(400) / fs)
    assert m.sparc(one, fs) > m.sparc(two, fs)
    assert m.sparc(one, fs) > m.sparc(noisy, fs)
    assert m.log_dimensionless_jerk(one, fs) > m.log_dimensionless_jerk(two, fs)
    assert m.log_dimensionless_jerk(one, fs) > m.log_dimensionless_jerk(noisy, fs)


@settings(max_examples=30, deadline=None)
@given(gain=st.floats(0.01, 100.0), n=st.integers(60, 600))
def test_smoothness_is_dimensionless_in_amplitude(gain: float, n: int) -> None:
    v = _min_jerk(n) * (1 + 0.2 * np.sin(np.linspace(0, 9, n)))
    fs = 100.0
    assert m.sparc(gain * v, fs) == pytest.approx(m.sparc(v, fs), abs=1e-9)
    assert m.log_dimensionless_jerk(gain * v, fs) == pytest.approx(
        m.log_dimensionless_jerk(v, fs), abs=1e-9)


@settings(max_examples=20, deadline=None)
@given(k=st.integers(2, 4))
def test_ldlj_is_invariant_to_duration(k: int) -> None:
    # the same shape sampled over k times the duration at the same rate: DJ is dimensionless,
    # so only discretisation differs (second differences over k times more samples)
    fs = 200.0
    a = m.log_dimensionless_jerk(_min_jerk(200), fs)
    b = m.log_dimensionless_jerk(_min_jerk(200 * k), fs)
    assert abs(a - b) < 0.01


def test_smoothness_input_errors_name_the_value() -> None:
    with pytest.raises(ValueError, match="speed"):
        m.sparc([1.0, float("nan"), 2.0], 100.0)
    with pytest.raises(ValueError, match="fs"):
        m.sparc([1.0, 2.0, 1.0], 0.0)
    with pytest.raises(ValueError, match="zero"):
        m.log_dimensionless_jerk(np.zeros(10), 100.0)


def test_velocity_peaks_count_submovements() -> None:
    fs = 100.0
    assert m.velocity_peaks(_min_jerk(100), fs) == 1
    three = np.concatenate([_min_jerk(80), _min_jerk(80), 0.5 * _min_jerk(80)])
    assert m.velocity_peaks(three, fs) == 3
    tiny = _min_jerk(100) + 0.02 * np.sin(np.linspace(0, 40 * np.pi, 100))  # ripple < 10 %
    assert m.velocity_peaks(tiny, fs) == 1
    assert m.velocity_peaks(np.zeros(50), fs) == 0


def test_tracking_and_cartesian_errors_known_answers() -> None:
    q = np.zeros((4, 2))
    q_ref = np.array([[0.1, 0.0], [-0.1, 0.0], [0.1, 0.2], [-0.1, 0.0]])
    rms, mx = m.tracking_errors(q_ref, q)
    assert rms[0] == pytest.approx(0.1) and rms[1] == pytest.approx(0.1)
    assert mx.tolist() == pytest.approx([0.1, 0.2])
    p = np.zeros((2, 2))
    crms, cmax = m.cartesian_errors(np.array([[0.003, 0.004], [0.0, 0.0]]), p)
    assert cmax == pytest.approx(0.005) and crms == pytest.approx(0.005 / math.sqrt(2))


def test_path_length_ratio_and_initial_direction() -> None:
    s = np.linspace(0, 1, 101)[:, None]
    ref = np.hstack([0.1 * s, 0 * s])  # 100 mm straight along +x
    detour = np.hstack([0.1 * s, 0.02 * np.sin(np.pi * s)])
    assert m.path_length(ref) == pytest.approx(0.1)
    assert m.path_length_ratio(ref, ref) == pytest.approx(1.0)
    assert m.path_length_ratio(detour, ref) > 1.0
    assert m.path_length_ratio(ref, np.zeros_like(ref)) is None
    tilted = np.hstack([0.1 * s * math.cos(0.3), 0.1 * s * math.sin(0.3)])
    assert m.initial_direction_error(tilted, ref) == pytest.approx(0.3, abs=1e-9)
    assert m.initial_direction_error(ref[:5], ref[:5]) is None  # never 20 mm from the start


def test_movement_time_time_in_and_rom() -> None:
    v = np.concatenate([np.zeros(50), _min_jerk(101), np.zeros(50)])
    mt = m.movement_time(v, 100.0)
    assert 0.85 < mt < 1.0  # the bell lasts 1 s; its tails are below 5 % of the peak
    t = np.array([0.0, 0.1, 0.2, 5.0, 5.1])  # a 4.8 s gap counts as nothing
    mask = np.array([True, True, True, True, False])
    assert m.time_in(mask, t) == pytest.approx(0.3)
    lo, hi = m.rom_reached(np.array([[0.0, 1.0], [0.5, 0.2], [-0.2, 0.4]]))
    assert lo.tolist() == [-0.2, 0.2] and hi.tolist() == [0.5, 1.0]


def test_drive_share_is_patient_when_the_arm_leads() -> None:
    n = 200
    q = np.column_stack([np.linspace(0, 1, n), np.zeros(n)])
    qd = np.gradient(q, 0.01, axis=0)
    dt = np.full(n, 0.01)
    behind = q - np.array([0.02, 0.0])  # the reference trails the arm: the patient drives
    ahead = q + np.array([0.02, 0.0])  # the reference leads: the robot pulls the arm
    assert m.drive_share(q, behind, qd, dt) == pytest.approx(1.0)
    assert m.drive_share(q, ahead, qd, dt) == pytest.approx(0.0)
    half = np.where(np.arange(n)[:, None] < n // 2, behind, ahead)
    assert m.drive_share(q, half, qd, dt) == pytest.approx(0.5, abs=0.02)
    assert m.drive_share(q, q, np.zeros_like(q), dt) is None


def test_lowpass_and_speed_profile() -> None:
    fs = 500.0
    t = np.arange(0, 2, 1 / fs)
    slow = np.sin(2 * np.pi * 1.0 * t)
    fast = 0.2 * np.sin(2 * np.pi * 60.0 * t)
    out = m.lowpass(slow + fast, fs, 6.0)
    assert np.max(np.abs(out[100:-100] - slow[100:-100])) < 0.01
    with pytest.raises(ValueError, match="cut-off"):
        m.lowpass(slow, fs, 300.0)
    p = np.column_stack([0.05 * t, 0 * t])  # 50 mm/s along x
    assert np.allclose(m.speed_profile(p, 1 / fs), 0.05)
    assert np.allclose(m.speed_profile(p, t), 0.05)


@settings(max_examples=25, deadline=None)
@given(n=st.integers(50, 6000), seed=st.integers(0, 10_000), fs=st.sampled_from([100.0, 500.0]))
def test_zoom_spectrum_equals_the_full_fft(n: int, seed: int, fs: float) -> None:
    rng = np.random.default_rng(seed)
    v = np.abs(rng.normal(size=n)) + 2.0 * np.hanning(n)
    assert m.sparc(v, fs, method="zoom") == pytest.approx(m.sparc(v, fs, method="fft"), abs=1e-9)
    with pytest.raises(ValueError, match="non-negative"):
        m.sparc(v - 1.0, fs, method="zoom")
