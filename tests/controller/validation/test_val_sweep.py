"""The speed sweep (``pneumarm validate --sweep``): its quick form on the twin gives the
documented shape, the slow circle is more accurate than the fast one, and the "highest speed
meeting the goal" rule is the contiguous-from-the-slowest one."""

from __future__ import annotations

import json

from typer.testing import CliRunner

from controller.validation.sweep import CIRCLE_GOAL_MM, TRACK_GOAL_DEG, highest_meeting
from pneumarm.cli import app


def test_highest_meeting_is_contiguous_from_the_slowest() -> None:
    rows = [
        {"v": 40.0, "meets_goal": True},
        {"v": 10.0, "meets_goal": True},
        {"v": 30.0, "meets_goal": False},
        {"v": 20.0, "meets_goal": True},
    ]
    assert highest_meeting(rows, "v") == 20.0
    assert highest_meeting([{"v": 1.0, "meets_goal": False}], "v") is None
    assert highest_meeting([], "v") is None


def test_quick_sweep_shape_and_sanity() -> None:
    result = CliRunner().invoke(
        app, ["validate", "--sweep", "--quick", "--json", "--sweep-speeds", "30,100"]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.output)
    assert data["controller"] == "fuzzy-pd"
    assert data["calibration"] == "measured"
    sw = data["sweep"]
    circle = sw["circle"]
    assert circle["goal_max_error_mm"] == CIRCLE_GOAL_MM
    speeds = [r["peak_speed_mm_s"] for r in circle["runs"]]
    assert speeds == [30.0, 100.0]
    for r in circle["runs"]:
        assert 0.0 <= r["max_abs_error_mm"] < 500.0
        assert r["meets_goal"] == (r["max_abs_error_mm"] <= CIRCLE_GOAL_MM)
        assert r["shoulder_max_abs_error_deg"] >= 0.0
    slow, fast = circle["runs"][0], circle["runs"][-1]
    # the flow-limited plant follows the slow circle better (seed 1: 10.9 vs 17.3 mm)
    assert slow["max_abs_error_mm"] < fast["max_abs_error_mm"]
    v = circle["highest_speed_meeting_goal_mm_s"]
    assert v is None or v in speeds
    for joint in ("shoulder", "elbow"):
        tr = sw[f"track_{joint}"]
        assert tr["goal_max_error_deg"] == TRACK_GOAL_DEG
        by_period = tr["by_period"]
        assert [p["period_s"] for p in by_period] == [16.0, 8.0]
        for p in by_period:
            assert abs(p["peak_speed_deg_s"] - 40.0 * 3.141592653589793 / p["period_s"]) < 1e-2
            runs = [r for r in tr["runs"] if r["period_s"] == p["period_s"]]
            assert p["max_abs_error_deg"] == max(r["max_abs_error_deg"] for r in runs)
    # the shoulder's slow cosine is tracked better than the fast one (seed 1: 3.7 vs 14.2 deg)
    sh = sw["track_shoulder"]["by_period"]
    assert sh[0]["max_abs_error_deg"] < sh[-1]["max_abs_error_deg"]


def test_sweep_rejects_bad_speeds() -> None:
    result = CliRunner().invoke(app, ["validate", "--sweep", "--quick", "--sweep-speeds", "x"])
    assert result.exit_code == 2
    assert "comma-separated numbers" in result.output
    result = CliRunner().invoke(app, ["validate", "--sweep", "--quick", "--sweep-periods=-5"])
    assert result.exit_code == 2
    assert "must be positive" in result.output
