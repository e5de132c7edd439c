"""The elbow's extension reach (``python -m controller.validation.reach``): the pushes drive the
valves they name, the passive patient is reached where the moderate one is not, and the tube's
windows are the reference's own."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from controller.validation.reach import (
    DITHER_START_DEG,
    main,
    new_extension,
    push,
    reach_report,
    render_reach,
    track_elbow_rest,
    tube_windows,
)
from controller.validation.references import Reference
from controller.validation.sweep import TRACK_GOAL_DEG


@pytest.fixture(scope="module")
def report() -> dict[str, Any]:
    return reach_report(seed=1, patient="spastic-moderate", quick=True)


def test_the_moderate_patients_elbow_stalls_above_the_tube(report: dict[str, Any]) -> None:
    """Seed 1, moderate: the strongest steady push, arriving moving, stops more than the goal
    above the lowest reference; only a start just above the stall (relaxed hysteresis) gets
    into the tube; the best dither stays outside it, and no dither gains in a tube window what
    the tube needs there."""
    assert report["reference_lowest_deg"] == pytest.approx(10.0, abs=1e-6)
    edge = report["tube_edge_deg"]
    assert edge == pytest.approx(10.0 + TRACK_GOAL_DEG)
    assert report["stall_deg"] > edge
    assert report["needed_beyond_stall_deg"] > 0.5
    assert report["steady_in_tube"] == [12.0]
    assert not report["dither_in_tube"]
    assert edge < report["best_dither"]["furthest_deg"] < report["stall_deg"]  # it does creep
    windows = report["tube_windows_s"]
    assert len(windows) == 2  # the two returns to 10 deg, not the start
    assert report["best_dither"]["window_s"] == max(windows)
    assert 0.0 < report["dither_gain_in_window_deg"] < report["needed_beyond_stall_deg"]
    for p in report["steady"]:
        assert p["flexion_kpa"] < 5.0 and p["extension_kpa"] > 200.0  # the valves it names
    assert "stall of the steady push" in render_reach(report)


def test_a_gain_counts_only_new_extension() -> None:
    """Extension beyond the furthest reached before: a lift and a return to where the arm was
    gains nothing, a new 0.5 deg in 0.5 s gains 0.5 in any window of at least 0.5 s."""
    t = np.arange(1, 1001) / 100.0  # 10 s at 100 Hz, t after each tick
    q = np.interp(t, [0.0, 2.0, 4.0, 5.0, 6.0, 6.5, 10.0], [15, 12, 12, 14, 12, 11.5, 11.5])
    assert new_extension(t, q, 1.0, 2.0, 1.0) == pytest.approx(0.5)
    assert new_extension(t, q, 1.0, 2.0, 0.25) == pytest.approx(0.25, abs=0.011)
    assert new_extension(t, q, 1.0, 7.0, 1.0) == 0.0  # nothing new after 7 s
    with pytest.raises(ValueError, match="window"):
        new_extension(t, q, 1.0, 9.5, 1.0)


def test_push_checks_its_hold_and_reports_a_gain_only_when_dithered() -> None:
    p = push(1, "spastic-moderate", DITHER_START_DEG, 1.0, 6.0, (1.0, 0.1, 1.0), window_s=1.0)
    assert p.gain_deg is not None and 0.0 < p.gain_deg <= p.start_deg - p.furthest_deg
    assert push(1, "spastic-moderate", DITHER_START_DEG, 1.0, 2.0).gain_deg is None
    with pytest.raises(ValueError, match="hold"):
        push(1, "spastic-moderate", DITHER_START_DEG, 1.0, 1.0)
    with pytest.raises(ValueError, match="dithered hold"):
        push(1, "spastic-moderate", DITHER_START_DEG, 1.0, 2.5, (1.0, 0.1, 1.0), window_s=1.0)


def test_the_passive_patient_is_pushed_past_the_rest_pose() -> None:
    """The same push extends the passive arm below 10 deg: the stall above is the reflex's."""
    p = push(1, "passive", DITHER_START_DEG, 1.0, 4.0)
    assert p.furthest_deg < 10.0


def test_no_push_leaves_the_arm_at_rest_and_reversals_move_it_back_up() -> None:
    idle = push(1, "spastic-moderate", 30.0, 0.0, 2.0)
    assert abs(idle.end_deg - 30.0) < 0.5
    up = push(1, "spastic-moderate", DITHER_START_DEG, 1.0, 4.0, dither=(0.5, 0.2, 1.0))
    assert up.end_deg > up.furthest_deg + 5.0


def test_tube_windows_match_the_raised_cosine() -> None:
    """A 40 deg raised cosine from 10 deg, period 10 s, two cycles: around a return the arm
    must be below the stall s while 10 + 20 (1 - cos(2 pi t / T)) < s - goal, i.e. for
    (T / pi) acos(1 - (s - goal - 10) / 20) s."""
    rate, period = 200.0, 10.0
    t = np.arange(round(2 * period * rate) + 1) / rate
    q = np.zeros((t.size, 2))
    q[:, 1] = np.radians(10.0 + 20.0 * (1.0 - np.cos(2.0 * math.pi * t / period)))
    ref = Reference("cos", t, q, np.zeros_like(q), np.zeros_like(q))
    stall = 13.0
    full = period / math.pi * math.acos(1.0 - (stall - TRACK_GOAL_DEG - 10.0) / 20.0)
    w = tube_windows(ref, stall)
    assert len(w) == 2  # the start's window is not a return
    assert w[0] == pytest.approx(full, abs=2.0 / rate)
    assert w[1] == pytest.approx(full / 2.0, abs=2.0 / rate)  # the run ends at the trough
    assert tube_windows(ref, 10.0 + TRACK_GOAL_DEG) == []
    assert tube_windows(track_elbow_rest(), stall) == pytest.approx(w, abs=0.05)


def test_cli_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--quick", "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["quick"] and rep["patient"] == "spastic-moderate" and rep["seed"] == 1
