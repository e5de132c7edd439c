"""Movement-quality metrics as pure numpy functions of arrays (no database, no I/O).

Everything is SI: angles in rad, positions in m (sagittal frame of docs/conventions.md: x
forward, y up, origin on the shoulder axis), speeds in m/s, times in s, sampling rates in Hz.
Arrays of joint angles have shape (N, 2) (shoulder absolute, elbow relative); hand positions
have shape (N, 2) (x, y). Reports convert to degrees / mm at their edges only
(``controller.model.units``).

Smoothness follows the published definitions (Balasubramanian et al., "On the analysis of
movement smoothness", JNER 2015; "A robust and sensitive metric for quantifying movement
smoothness", IEEE TBME 2012): SPARC is the negative arc length of the normalised Fourier
magnitude spectrum of the SPEED profile, below an adaptive cut-off; the dimensionless jerk is
``-(T^3 / v_peak^2) * integral(|d2v/dt2|^2 dt)`` and LDLJ is ``-ln|DJ|``. Both are valid on speed
profiles only (Front. Bioeng. Biotechnol. 2021, doi 10.3389/fbioe.2020.558771).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import numpy.typing as npt
from scipy.signal import ZoomFFT, butter, find_peaks, sosfiltfilt

__all__ = [
    "FloatArray",
    "cartesian_errors",
    "dimensionless_jerk",
    "drive_share",
    "initial_direction_error",
    "log_dimensionless_jerk",
    "lowpass",
    "movement_time",
    "path_length",
    "path_length_ratio",
    "rom_reached",
    "sparc",
    "speed_profile",
    "time_in",
    "tracking_errors",
    "velocity_peaks",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]


def _finite_1d(name: str, x: npt.ArrayLike, min_len: int = 1) -> FloatArray:
    a = np.asarray(x, dtype=np.float64).reshape(-1)
    if a.shape[0] < min_len:
        raise ValueError(f"{name} needs at least {min_len} samples, got {a.shape[0]}")
    if not bool(np.all(np.isfinite(a))):
        raise ValueError(f"{name} must be finite (found NaN or inf)")
    return a


def _rate(fs: float) -> float:
    if not (math.isfinite(fs) and fs > 0):
        raise ValueError(f"sampling rate fs must be a positive finite number of Hz, got {fs!r}")
    return float(fs)


# --------------------------------------------------------------------------- smoothness


@functools.lru_cache(maxsize=64)
def _zoom(n: int, k: int, step: float, fs: float) -> ZoomFFT:
    """The chirp-z transform of ``n`` samples onto the bins 0, step, .., k * step Hz."""
    return ZoomFFT(n, [0.0, k * step], m=k + 1, fs=fs, endpoint=True)


def _band_spectrum(
    v: FloatArray, fs: float, padlevel: int, fc: float, method: str
) -> tuple[FloatArray, FloatArray]:
    """Frequencies <= fc (Hz) of the ``2 ** (ceil(log2 N) + padlevel)``-point DFT of ``v`` and
    the magnitude there normalised by the spectrum's maximum.

    ``fft``: the whole zero-padded FFT. ``zoom``: only the bins <= fc, by the chirp-z zoom FFT
    (same values to ~1e-15; 3-5x faster for long profiles); valid for a non-negative profile,
    whose spectrum peaks at 0 Hz (|sum v e^-iwt| <= sum v), so the maximum is ``sum(v)``."""
    length = 1 << math.ceil(math.log2(v.shape[0]))
    nfft = length << padlevel
    step = fs / nfft
    if method == "zoom":
        k = min(math.floor(fc / step + 1e-9), nfft // 2)
        if k < 1:
            return np.zeros(1), np.ones(1)
        # trailing zeros change no DFT value: padding to the power of two lets every profile
        # of that size share one (cached) transform
        padded = np.concatenate([v, np.zeros(length - v.shape[0])])
        mag = np.abs(_zoom(length, k, step, fs)(padded))
        return np.arange(k + 1) * step, mag / float(v.sum())
    mag = np.abs(np.fft.rfft(v, nfft))  # one-sided: fs / 2 >= fc for any sensible rate
    peak = float(mag.max())
    freq = np.arange(mag.shape[0]) * step
    keep = freq <= fc
    return freq[keep], mag[keep] / peak


def sparc(
    speed: npt.ArrayLike,
    fs: float,
    padlevel: int = 4,
    fc: float = 10.0,
    amp_th: float = 0.05,
    *,
    method: str = "auto",
) -> float:
    """Spectral arc length (SPARC, dimensionless, <= 0; closer to 0 is smoother).

    ``speed`` (N,) m/s (any unit: the spectrum is normalised), sampled at ``fs`` Hz. The
    spectrum is the |FFT| zero-padded to ``2 ** (ceil(log2 N) + padlevel)`` points and
    normalised by its maximum; only frequencies ``<= fc`` Hz are kept, then the band is cut to
    the first .. last frequency whose magnitude is ``>= amp_th``. The result is minus the length
    of the curve (f / f_band, M(f)) over that band, f_band being its width.

    ``method``: ``fft`` (the whole spectrum), ``zoom`` (only the band, for non-negative
    profiles such as a speed) or ``auto`` (zoom for non-negative profiles of >= 1000
    samples); the results agree to ~1e-12."""
    v = _finite_1d("speed", speed, 2)
    fs = _rate(fs)
    if padlevel < 0:
        raise ValueError(f"padlevel must be >= 0, got {padlevel}")
    if not bool(np.any(v != 0.0)):
        raise ValueError("speed is identically zero: SPARC is undefined for no movement")
    if method not in ("auto", "fft", "zoom"):
        raise ValueError(f"method must be auto, fft or zoom, got {method!r}")
    nonneg = bool(np.all(v >= 0.0))
    if method == "zoom" and not nonneg:
        raise ValueError("method zoom needs a non-negative profile (a speed)")
    use = method if method != "auto" else ("zoom" if nonneg and v.shape[0] >= 1000 else "fft")
    f_sel, m_sel = _band_spectrum(v, fs, padlevel, fc, use)
    above = np.flatnonzero(m_sel >= amp_th)
    lo, hi = int(above[0]), int(above[-1])
    f_sel, m_sel = f_sel[lo : hi + 1], m_sel[lo : hi + 1]
    if f_sel.shape[0] < 2:
        return 0.0
    width = float(f_sel[-1] - f_sel[0])
    arc = np.sqrt((np.diff(f_sel) / width) ** 2 + np.diff(m_sel) ** 2)
    return -float(arc.sum())


def dimensionless_jerk(speed: npt.ArrayLike, fs: float) -> float:
    """Dimensionless jerk of a speed profile (<= 0; closer to 0 is smoother).

    ``speed`` (N,) m/s at ``fs`` Hz: ``-(T^3 / v_peak^2) * sum((d2v/dt2)^2) * dt`` with
    ``T = N / fs`` s, ``v_peak = max|v|`` and the second derivative by second differences."""
    v = _finite_1d("speed", speed, 3)
    dt = 1.0 / _rate(fs)
    peak = float(np.max(np.abs(v)))
    if peak == 0.0:
        raise ValueError("speed is identically zero: the dimensionless jerk is undefined")
    jerk = np.diff(v, 2) / (dt * dt)
    duration = v.shape[0] * dt
    return -(duration**3 / peak**2) * float(np.dot(jerk, jerk)) * dt


def log_dimensionless_jerk(speed: npt.ArrayLike, fs: float) -> float:
    """LDLJ = ``-ln |dimensionless_jerk(speed, fs)|`` (dimensionless; higher is smoother)."""
    return -math.log(abs(dimensionless_jerk(speed, fs)))


# --------------------------------------------------------------------------- kinematics


def lowpass(x: npt.ArrayLike, fs: float, fc: float = 6.0, order: int = 2) -> FloatArray:
    """Zero-phase Butterworth low-pass (forward-backward, so the effective order is doubled)
    along axis 0. ``x`` (N,) or (N, k) in any unit, ``fs`` Hz, cut-off ``fc`` Hz. Arrays too
    short to filter are returned unchanged (as float64)."""
    a = np.asarray(x, dtype=np.float64)
    fs = _rate(fs)
    if not (0 < fc < fs / 2):
        raise ValueError(f"cut-off fc must lie in (0, fs/2) = (0, {fs / 2:g}) Hz, got {fc!r}")
    sos = butter(order, fc, btype="low", fs=fs, output="sos")
    padlen = 3 * (2 * len(sos) + 1)
    if a.shape[0] <= padlen:
        return a.copy()
    out: FloatArray = sosfiltfilt(sos, a, axis=0)
    return out


def speed_profile(p: npt.ArrayLike, t: npt.ArrayLike | float) -> FloatArray:
    """Speed (N,) m/s of hand positions ``p`` (N, 2) m at times ``t`` (N,) s, or uniformly
    spaced by ``t`` s when a scalar (central differences, one-sided at the ends)."""
    pos = np.asarray(p, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2 or pos.shape[0] < 2:
        raise ValueError(f"p must have shape (N >= 2, 2), got {pos.shape}")
    if np.ndim(t) == 0:
        step = float(t)  # type: ignore[arg-type]
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f"the sample spacing must be a positive number of s, got {t!r}")
        vel = np.gradient(pos, step, axis=0)
    else:
        tt = _finite_1d("t", t, 2)
        if tt.shape[0] != pos.shape[0]:
            raise ValueError(f"p has {pos.shape[0]} samples but t has {tt.shape[0]}")
        vel = np.gradient(pos, tt, axis=0)
    out: FloatArray = np.hypot(vel[:, 0], vel[:, 1])
    return out


def path_length(p: npt.ArrayLike) -> float:
    """Length (m) of the polyline through hand positions ``p`` (N, 2) m."""
    pos = np.asarray(p, dtype=np.float64)
    if pos.shape[0] < 2:
        return 0.0
    d = np.diff(pos, axis=0)
    return float(np.hypot(d[:, 0], d[:, 1]).sum())


def path_length_ratio(p: npt.ArrayLike, p_ref: npt.ArrayLike) -> float | None:
    """Measured hand path length over the reference's over the same samples (1 = as
    prescribed, > 1 = detours or tremor); None when the reference does not move (< 1 mm)."""
    ref = path_length(p_ref)
    if ref < 1e-3:
        return None
    return path_length(p) / ref


def tracking_errors(q_ref: npt.ArrayLike, q: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(RMS, max |error|) per joint, each (2,) rad, of ``q_ref - q`` (both (N, 2) rad)."""
    e = np.asarray(q_ref, dtype=np.float64) - np.asarray(q, dtype=np.float64)
    if e.ndim != 2 or e.shape[0] == 0:
        raise ValueError(f"q_ref and q must be (N, 2) with N >= 1, got {e.shape}")
    return np.sqrt(np.mean(e * e, axis=0)), np.max(np.abs(e), axis=0)


def cartesian_errors(p_ref: npt.ArrayLike, p: npt.ArrayLike) -> tuple[float, float]:
    """(RMS, max) of the hand's distance (m) from the reference, ``p_ref`` and ``p`` (N, 2) m."""
    d = np.asarray(p_ref, dtype=np.float64) - np.asarray(p, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] == 0:
        raise ValueError(f"p_ref and p must be (N, 2) with N >= 1, got {d.shape}")
    dist = np.hypot(d[:, 0], d[:, 1])
    return float(np.sqrt(np.mean(dist * dist))), float(dist.max())


def rom_reached(q: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    """(min, max) per joint, each (2,) rad, of joint angles ``q`` (N, 2) rad (filter first:
    single-sample spikes would otherwise widen the range)."""
    a = np.asarray(q, dtype=np.float64)
    if a.ndim != 2 or a.shape[0] == 0:
        raise ValueError(f"q must be (N, 2) with N >= 1, got {a.shape}")
    return a.min(axis=0), a.max(axis=0)


def movement_time(speed: npt.ArrayLike, fs: float, threshold: float = 0.05) -> float:
    """Time (s) from the first to the last sample whose speed exceeds ``threshold`` x the peak
    speed (``speed`` (N,) m/s at ``fs`` Hz); 0 without movement."""
    v = _finite_1d("speed", speed)
    peak = float(v.max())
    if peak <= 0.0:
        return 0.0
    above = np.flatnonzero(v > threshold * peak)
    return float(above[-1] - above[0]) / _rate(fs)


def velocity_peaks(
    speed: npt.ArrayLike, fs: float, min_prominence: float = 0.1, min_separation: float = 0.1
) -> int:
    """Number of speed maxima (Kinarm's speed maxima count, InMotion's submovements).

    ``speed`` (N,) m/s at ``fs`` Hz, low-pass filtered beforehand. A maximum counts when its
    prominence is at least ``min_prominence`` x the peak speed and it is at least
    ``min_separation`` s from a higher one. A single bell-shaped profile gives 1."""
    v = _finite_1d("speed", speed)
    peak = float(v.max())
    if peak <= 0.0:
        return 0
    padded = np.concatenate(([0.0], v, [0.0]))  # a maximum at either end still counts
    idx, _ = find_peaks(
        padded,
        prominence=min_prominence * peak,
        distance=max(1, round(min_separation * _rate(fs))),
    )
    return int(idx.shape[0])


def initial_direction_error(
    p: npt.ArrayLike, p_ref: npt.ArrayLike, distance: float = 0.02
) -> float | None:
    """Angle (rad, in [0, pi]) between the hand's initial direction and the reference's.

    The initial direction is the displacement from the first sample to the first sample at
    least ``distance`` m (default 20 mm, about Kinarm's early-movement window) from it, for the
    hand ``p`` (N, 2) m and the reference ``p_ref`` (N, 2) m separately. None when either never
    moves that far."""
    pos = np.asarray(p, dtype=np.float64)
    ref = np.asarray(p_ref, dtype=np.float64)

    def direction(x: FloatArray) -> FloatArray | None:
        d = x - x[0]
        far = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) >= distance)
        return None if far.shape[0] == 0 else d[far[0]]

    a, b = direction(pos), direction(ref)
    if a is None or b is None:
        return None
    cos = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.acos(min(1.0, max(-1.0, cos)))


def time_in(mask: npt.ArrayLike, t: npt.ArrayLike, max_gap: float = 0.5) -> float:
    """Seconds for which ``mask`` (N,) bool holds, at sample times ``t`` (N,) s: each sample
    counts for the interval to the next one; an interval longer than ``max_gap`` s (a telemetry
    gap: nothing is known there) counts as 0."""
    m = np.asarray(mask, dtype=bool).reshape(-1)
    tt = np.asarray(t, dtype=np.float64).reshape(-1)
    if m.shape != tt.shape:
        raise ValueError(f"mask and t must have the same shape, got {m.shape} and {tt.shape}")
    if tt.shape[0] < 2:
        return 0.0
    dt = np.diff(tt)
    dt = np.where((dt > 0) & (dt <= max_gap), dt, 0.0)
    return float(np.sum(dt[m[:-1]]))


def drive_share(
    q: npt.ArrayLike, q_ref: npt.ArrayLike, qd: npt.ArrayLike, dt: npt.ArrayLike
) -> float | None:
    """ESTIMATED share (0..1) of the movement that the patient drove, from commanded vs
    measured progress.

    ``q``, ``q_ref`` (N, 2) rad measured and commanded joint angles, ``qd`` (N, 2) rad/s the
    (filtered) measured joint velocity, ``dt`` (N,) s the sample intervals. Each sample's
    joint-space movement ``|qd| dt`` counts as patient-driven when the arm is at or ahead of the
    commanded reference along its direction of motion (``(q - q_ref) . qd >= 0``: the robot's
    position loop pulls back, or is dragged along, as in path guidance), robot-driven when the
    reference leads the arm. The result is the patient-driven movement over all movement; None
    without movement. No force is measured: this is a kinematic estimate (see docs/reports.md)."""
    qa = np.asarray(q, dtype=np.float64)
    ra = np.asarray(q_ref, dtype=np.float64)
    va = np.asarray(qd, dtype=np.float64)
    da = np.asarray(dt, dtype=np.float64).reshape(-1)
    step = np.hypot(va[:, 0], va[:, 1]) * da
    total = float(step.sum())
    if total <= 1e-9:
        return None
    lead = np.einsum("ij,ij->i", qa - ra, va)
    return float(step[lead >= 0.0].sum() / total)
