"""Session summary metrics from telemetry."""

from __future__ import annotations

import numpy as np
import pytest

from backend.telemetry.codec import SampleBlock
from backend.telemetry.metrics import measured_rom, session_summary
from backend.telemetry.synthetic import synthetic_session


def test_summary_of_a_synthetic_circle() -> None:
    b = synthetic_session(30.0, seed=4, speed=0.06, radius=0.1)
    s = session_summary(b)
    assert s["samples"] == 15000
    assert s["rate_hz"] == pytest.approx(500.0, rel=1e-3)
    # 0.06 m/s for ~29.5 s (1 s smooth start): path ~ 1.75 m, robust to sensor noise
    assert s["path_length_m"] == pytest.approx(0.06 * 29.5, rel=0.05)
    assert 0.055 < s["peak_ee_speed_m_s"] < 0.12
    for j in ("shoulder", "elbow"):
        assert 0 < s["rms_error_rad"][j] < s["max_abs_error_rad"][j] < 0.1
    rom = s["rom_rad"]
    q = b.values["q_shoulder"]
    assert q.min() <= rom["shoulder_min"] < rom["shoulder_max"] <= q.max()


def test_rom_ignores_isolated_spikes() -> None:
    n = 10_000
    q = np.linspace(-1.0, 0.0, n)
    q[5000] = 3.0
    b = SampleBlock(np.arange(n), np.arange(n) / 500.0, {"q_shoulder": q, "q_elbow": q + 1.5})
    rom = measured_rom(b)
    assert rom is not None and rom["shoulder_max"] < 0.01


def test_empty_and_partial() -> None:
    assert session_summary(SampleBlock(np.empty(0, np.int64), np.empty(0))) == {"samples": 0}
    b = SampleBlock(np.arange(3), np.arange(3) / 10.0, {"p_sh_flex": np.ones(3)})
    s = session_summary(b)
    assert "rms_error_rad" not in s and "rom_rad" not in s
    assert measured_rom(b) is None


def test_not_measured_samples_never_make_nan() -> None:
    import json

    b = synthetic_session(5.0, seed=9)
    b.values["q_elbow"][100:400] = np.nan  # sensor dropout
    b.values["q_ref_shoulder"][:] = np.nan
    s = session_summary(b)
    json.dumps(s, allow_nan=False)  # raises on NaN/inf
    assert s["rom_rad"]["elbow_max"] > s["rom_rad"]["elbow_min"]
    assert "rms_error_rad" not in s
    nan_only = SampleBlock(
        np.arange(3),
        np.arange(3) / 10.0,
        {"q_shoulder": np.full(3, np.nan), "q_elbow": np.full(3, np.nan)},
    )
    assert measured_rom(nan_only) is None
    json.dumps(session_summary(nan_only), allow_nan=False)
