"""benchmarks/protocol_robots.py: the load test's robots (link traffic of N robots, one process).

Through the real server (the soak harness with ``robot_kind="protocol"``): every sample a robot
recorded is stored exactly once, its sessions complete on the planned duration, the live viewer
gets decimated telemetry; plus the acknowledgement bookkeeping on its own."""

from __future__ import annotations

from pathlib import Path

import pytest

from benchmarks.protocol_robots import TEMPLATE, ProtocolRobot, waveform
from benchmarks.soak import soak
from controller.protocol import TELEMETRY_CHANNELS, Ack

pytestmark = [pytest.mark.slow, pytest.mark.timeout(600)]


def test_protocol_robots_through_the_server_lose_nothing() -> None:
    res = soak(2, 12.0, 1, 1, reps=1, rss_every=2.0, robot_kind="protocol")
    m = res["metrics"]
    assert m["robot_kind"] == "protocol"
    assert m["sessions"] >= 2 and m["samples_total"] > 0
    assert m["lost_samples"] == 0 and m["gaps_or_overlaps"] == 0
    assert m["sessions_without_controller_count"] == 0
    assert m["sessions_completed"] >= 1, "a job ends by itself after its planned duration"
    assert m["sessions_stopped_protective"] == 0  # no supervisor in a protocol robot
    assert m["live_telemetry_samples_per_viewer_mean"] > 50, "the viewer sees every session"
    assert "protocol robots" in " ".join(res["notes"])


def test_acks_release_only_the_acknowledged_prefix(tmp_path: Path) -> None:
    r = ProtocolRobot("ws://127.0.0.1:1/x", "t", "R-1", 0, tmp_path / "c.log")
    r.recording = "s1"
    batches = [r._batch("s1", 50) for _ in range(3)]
    assert [b.seq_start for b in batches] == [0, 50, 100]
    r._acked(Ack(id=1, ref_id=batches[1].id, through_seq=99))
    assert sorted(b.seq_start for b in r.unacked.values()) == [100]
    st = r._spool_status()
    assert [(s.session_id, s.first_unacked_seq, s.last_seq) for s in st] == [("s1", 100, 149)]
    r._acked(Ack(id=2, ref_id=999_999, through_seq=10_000))  # unknown batch: nothing happens
    assert len(r.unacked) == 1
    r.write_log()
    assert "telemetry of session s1: 150 samples recorded" in (tmp_path / "c.log").read_text()


def test_waveform_has_every_channel_but_t() -> None:
    w = waveform(3)
    assert w.shape == (len(TELEMETRY_CHANNELS) - 1, TEMPLATE) and str(w.dtype) == "float32"
