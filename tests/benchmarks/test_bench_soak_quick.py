"""`pneumarm bench soak --json --quick` (issue 9's soak harness, 2 robots for 15 s): the real
server, real controllers, console users and a live viewer. Checks the invariants only (nothing
lost by sequence, every session accounted for, the figures present); no timing assertions."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from pneumarm.cli import app

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def test_bench_soak_quick_loses_nothing() -> None:
    res = CliRunner().invoke(app, ["bench", "soak", "--json", "--quick"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["name"] == "soak" and out["command"] == "pneumarm bench soak --json --quick"
    m = out["metrics"]
    assert m["robots"] == 2 and m["users"] == 2 and m["viewers"] == 1
    assert m["sessions"] >= 2 and m["samples_total"] > 0
    assert m["lost_samples"] == 0 and m["gaps_or_overlaps"] == 0
    assert m["sessions_without_controller_count"] == 0, "every session's count is known"
    assert m["goal_no_loss"] is True
    ended = sum(m[k] for k in ("sessions_completed", "sessions_stopped_protective",
                               "sessions_stopped_at_end", "sessions_aborted",
                               "sessions_stopped_other", "sessions_start_refused"))  # fmt: skip
    assert ended == m["sessions"], "every session the drivers made ended in a known way"
    assert m["api_requests"] > 0 and m["api_p50_ms"] <= m["api_p99_ms"]
    assert m["live_messages_per_viewer_min"] > 0, "the viewer got at least its hello"
    assert m["rss_server_mb_start"] > 0 and len(m["rss_server_series_mb"]) >= 2
