"""The versioned session analysis on synthetic telemetry (no database): repetitions from the
exercise geometry, stops from the state channel or events, measured vs twin-only channels,
the active-mode drive share, the fallbacks."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from backend.reports.analysis import (
    ANALYSIS_VERSION,
    RUNTIME_STATE_CODES,
    SessionContext,
    StopEvent,
    analyse_block,
    stop_intervals_from_events,
)
from backend.reports.definitions import METRIC_BY_KEY
from backend.telemetry.codec import SampleBlock
from backend.telemetry.synthetic import synthetic_session

CIRCLE = {"path": {"kind": "circle", "centre": [0.42, -0.30], "radius": 0.10},
          "timing": {"max_ee_speed": 0.06, "repetitions": 10, "rest": 0.0}}


@pytest.fixture(scope="module")
def block() -> SampleBlock:
    return synthetic_session(45.0, 500.0, seed=7)


def test_state_codes_match_the_controller() -> None:
    from controller.link.telemetry import STATE_CODES

    assert STATE_CODES == RUNTIME_STATE_CODES


def test_repetitions_follow_the_exercise_geometry(block: SampleBlock) -> None:
    r = analyse_block(block, SessionContext(mode="passive", spec=CIRCLE))
    assert r["analysis_version"] == ANALYSIS_VERSION
    assert r["info"]["segmentation"] == "spec"
    s = r["session"]
    # 45 s at 60 mm/s around a 628 mm circle: 4 complete laps (the first after a 1 s ramp)
    assert s["repetitions_completed"] == 4 and s["repetitions_prescribed"] == 10
    done = [x for x in r["repetitions"] if x["complete"]]
    for rep in done:
        assert rep["metrics"]["path_length"] == pytest.approx(0.628, rel=0.05)
        assert rep["metrics"]["path_length_ratio"] == pytest.approx(1.0, abs=0.02)
        assert rep["metrics"]["mean_speed"] == pytest.approx(0.06, rel=0.1)
    # consecutive repetitions share their boundary sample
    for a, b in itertools.pairwise(done):
        assert b["t_start"] == pytest.approx(a["t_end"], abs=0.01)
    assert s["drive_share"] is None  # passive: the robot drives
    for key, value in s.items():
        assert key in METRIC_BY_KEY
        assert value is None or np.isfinite(value)


def test_clinical_metrics_use_measured_angles_only(block: SampleBlock) -> None:
    base = analyse_block(block, SessionContext(mode="passive", spec=CIRCLE))["session"]
    moved = {k: v.copy() for k, v in block.values.items()}
    moved["q_true_shoulder"] = moved["q_true_shoulder"] + 0.05  # only the twin's truth changes
    other = analyse_block(SampleBlock(block.seq, block.t, moved),
                          SessionContext(mode="passive", spec=CIRCLE))["session"]
    for key, m in METRIC_BY_KEY.items():
        if key in base and not m.twin_only:
            assert other[key] == base[key], key
    assert other["sensor_error_rms_shoulder"] > base["sensor_error_rms_shoulder"] + 0.04
    no_truth = {k: v for k, v in block.values.items() if not k.startswith("q_true")}
    r = analyse_block(SampleBlock(block.seq, block.t, no_truth), SessionContext(spec=CIRCLE))
    assert not r["info"]["twin_only_present"]
    assert not any(METRIC_BY_KEY[k].twin_only for k in r["session"])


def test_protective_stop_from_the_state_channel(block: SampleBlock) -> None:
    v = {k: x.copy() for k, x in block.values.items()}
    v["state"][(block.t >= 10.0) & (block.t < 13.0)] = RUNTIME_STATE_CODES["holding"]
    v["state"][(block.t >= 20.0) & (block.t < 21.0)] = RUNTIME_STATE_CODES["holding"]
    v["state"][(block.t >= 30.0) & (block.t < 30.5)] = RUNTIME_STATE_CODES["estopped"]
    s = analyse_block(SampleBlock(block.seq, block.t, v), SessionContext(spec=CIRCLE))["session"]
    assert s["time_protective_stop"] == pytest.approx(4.0, abs=0.005)
    assert s["time_estop"] == pytest.approx(0.5, abs=0.005)
    assert s["protective_stops"] == 2
    assert s["time_running"] == pytest.approx(45.0 - 4.5, abs=0.01)


def test_stop_intervals_from_events() -> None:
    ev = [StopEvent(2.0, "stop", {"robot_state": "holding"}),
          StopEvent(None, "note"),
          StopEvent(4.5, "state_change", {"from": "paused", "to": "running"}),
          StopEvent(8.0, "estop")]
    assert stop_intervals_from_events(ev, 10.0) == [(2.0, 4.5, "holding"), (8.0, 10.0, "estopped")]


def test_active_mode_drive_share(block: SampleBlock) -> None:
    # the "patient" leads: the commanded angle trails the measured one by 20 ms
    v = {k: x.copy() for k, x in block.values.items()}
    for j in ("shoulder", "elbow"):
        q = v[f"q_{j}"]
        v[f"q_ref_{j}"] = np.concatenate([np.full(10, q[0]), q[:-10]])
    led = analyse_block(SampleBlock(block.seq, block.t, v),
                        SessionContext(mode="active-assistive", spec=CIRCLE))["session"]
    pulled = analyse_block(block, SessionContext(mode="active-assistive", spec=CIRCLE))["session"]
    assert led["drive_share"] > 0.8
    assert pulled["drive_share"] < 0.2  # the synthetic arm lags its reference (robot-driven)


def test_fallbacks_without_spec_or_angles(block: SampleBlock) -> None:
    r = analyse_block(block, SessionContext(mode="passive", spec=None))
    assert r["info"]["segmentation"] == "speed"
    assert r["session"]["repetitions_prescribed"] is None
    bad = analyse_block(block, SessionContext(spec={"path": {"kind": "nonsense"}}))
    assert bad["info"]["segmentation"] == "speed" and bad["info"]["notes"]
    empty = analyse_block(SampleBlock(np.arange(5), np.arange(5) / 500.0, {}))
    assert empty["session"] == {} and "no joint-angle telemetry" in empty["info"]["notes"][0]


def test_an_incomplete_last_repetition_is_reported_not_counted(block: SampleBlock) -> None:
    spec = {**CIRCLE, "timing": {**CIRCLE["timing"], "repetitions": 5}}
    r = analyse_block(block, SessionContext(spec=spec))
    assert [x["complete"] for x in r["repetitions"]] == [True, True, True, True, False]
    assert r["session"]["repetitions_completed"] == 4
