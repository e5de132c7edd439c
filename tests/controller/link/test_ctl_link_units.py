"""Units of the controller link without a network: URL and settings validation, the backoff,
the telemetry ring (sessions, numbering, written commands, overruns), batches, local job
planning, the controller cache, and the uplink's spool-before-send order and ack capping."""

from __future__ import annotations

import asyncio
import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from ctl_link_helpers import MACHINE_ENVELOPE, MODEL, job, step_spec

from controller.link.client import backoff_delay
from controller.link.config import LinkConfig, link_url
from controller.link.jobs import ControllerCache, JobRejected, runtime_job
from controller.link.telemetry import STATE_CODES, Segment, TelemetryRing, make_batches
from controller.link.uplink import TelemetryUplink
from controller.protocol import TELEMETRY_CHANNELS, Ack, ErrorMsg, decode, unpack_channels
from controller.runtime.spool import Spool
from controller.runtime.telemetry import TelemetryRecord

C = {name: i for i, name in enumerate(TELEMETRY_CHANNELS)}


def test_link_url_forms() -> None:
    assert link_url("https://c.example") == "wss://c.example/api/v1/robots/link"
    assert link_url("http://127.0.0.1:8000/") == "ws://127.0.0.1:8000/api/v1/robots/link"
    assert link_url("wss://c.example/custom/link") == "wss://c.example/custom/link"
    for bad in ("ftp://c.example", "c.example", "ws://"):
        with pytest.raises(ValueError, match="server URL"):
            link_url(bad)


def test_link_config_refuses_bad_values() -> None:
    ok = {"server": "ws://h", "robot_id": "R", "token": "t"}
    LinkConfig(**ok)
    with pytest.raises(ValueError, match="token is empty"):
        LinkConfig(**{**ok, "token": " "})
    with pytest.raises(ValueError, match="backoff_initial"):
        LinkConfig(**ok, backoff_initial=0.0)
    with pytest.raises(ValueError, match="backoff_max must be >= backoff_initial"):
        LinkConfig(**ok, backoff_initial=2.0, backoff_max=1.0)
    with pytest.raises(ValueError, match="max_batch_samples"):
        LinkConfig(**ok, max_batch_samples=6000)


def test_backoff_grows_exponentially_with_jitter_up_to_the_cap() -> None:
    rng = random.Random(1)
    for attempt in range(12):
        d = min(5.0, 0.1 * 2**attempt)
        xs = [backoff_delay(attempt, 0.1, 5.0, rng) for _ in range(200)]
        assert min(xs) >= d / 2 and max(xs) <= d
        assert max(xs) - min(xs) > d / 4, "jitter spreads the reconnects"
    assert backoff_delay(10**6, 0.1, 5.0, rng) <= 5.0


def _rec(state: str, job_id: str, t: float, duty: list[float] | None = None) -> TelemetryRecord:
    r = TelemetryRecord()
    r.state, r.job_id, r.t = state, job_id, t
    r.q_meas[:] = (0.1, 0.2)
    r.duty[:] = duty or [0.5, 0.0, 0.0, 0.25, 0.0, 0.0, 0.0, 0.0]
    r.flags = 5
    return r


def test_ring_records_a_session_from_running_to_idle() -> None:
    truth = np.array([1.0, 2.0])

    def true_angles(out: Any) -> bool:
        out[:] = truth
        return True

    ring = TelemetryRing(64, true_angles)
    ring(_rec("armed", "j", 0.0))  # nothing expected yet
    ring.expect("j", "s", first_seq=7)
    ring(_rec("armed", "j", 0.1))  # not running yet
    assert ring.drain() == []
    for k in range(5):
        ring(_rec("running", "j", 1.0 + 0.01 * k))
    ring(_rec("holding", "j", 1.05))
    ring(_rec("idle", "", 1.06))  # job dropped: the last recorded tick
    ring(_rec("idle", "", 1.07))
    (seg,) = ring.drain()
    assert (seg.session_id, seg.seq_start, seg.n) == ("s", 7, 7)
    d = seg.data
    np.testing.assert_allclose(d[:5, C["t"]], [0.0, 0.01, 0.02, 0.03, 0.04], atol=1e-6)
    assert d[5, C["state"]] == STATE_CODES["holding"] and d[6, C["state"]] == STATE_CODES["idle"]
    # u is the command WRITTEN: supply minus exhaust duty of each couple
    np.testing.assert_allclose(d[0, C["u_sh_flex"] : C["u_el_ext"] + 1], [0.5, -0.25, 0.0, 0.0])
    np.testing.assert_allclose(d[0, C["q_true_shoulder"] :], [1.0, 2.0])
    assert d[0, C["safety"]] == 5 and np.isnan(d[0, C["p_sh_flex"]])
    assert ring.recorded() == {"s": 14} and ring.recording is None
    # the same session again continues its numbering and its clock
    ring.expect("j2", "s")
    ring(_rec("running", "j2", 3.0))
    (seg2,) = ring.drain()
    assert seg2.seq_start == 14 and math.isclose(float(seg2.data[0, C["t"]]), 2.0, abs_tol=1e-6)


def test_ring_counts_overruns_and_keeps_the_newest() -> None:
    ring = TelemetryRing(16)
    ring.expect("j", "s")
    for k in range(40):
        ring(_rec("running", "j", 0.01 * k))
    (seg,) = ring.drain()
    assert ring.overruns == 24 and seg.n == 16 and seg.seq_start == 24


def test_ring_keeps_time_exact_to_the_wire_late_in_a_session() -> None:
    """Ticks 2 ms apart 30 min into a session reach the batch as distinct, exact float64
    times (protocol v2; the float32 column would step by 122 us)."""
    ring = TelemetryRing(64)
    ring.expect("j", "s")
    t0 = 100.0
    ring(_rec("running", "j", t0))  # the session's first tick: t = 0
    ticks = [t0 + 1800.0 + 0.002 * k + 3e-6 for k in range(20)]
    for t in ticks:
        ring(_rec("running", "j", t))
    (seg,) = ring.drain()
    (b,) = make_batches([seg], lambda: 1)
    got = np.frombuffer(b.channels["t"], dtype="<f8")
    np.testing.assert_allclose(got[1:], np.array(ticks) - t0, rtol=0, atol=1e-9)
    assert bool(np.all(np.diff(got) > 0.0019))
    f32 = seg.data[1:, C["t"]].astype(np.float64)  # what v1 put on the wire
    assert float(np.max(np.abs(f32 - (np.array(ticks) - t0)))) > 1e-5


def test_batches_split_and_replace_infinity_by_nan() -> None:
    data = np.zeros((2500, len(TELEMETRY_CHANNELS)), dtype=np.float32)
    data[:, C["t"]] = np.arange(2500) * 0.002
    data[3, C["p_sh_flex"]] = np.inf
    ids = iter(range(100, 200))
    batches = make_batches([Segment("s", 10, data)], lambda: next(ids), max_samples=1000)
    assert [(b.seq_start, b.n, b.id) for b in batches] == [(10, 1000, 100), (1010, 1000, 101),
                                                           (2010, 500, 102)]  # fmt: skip
    cols = unpack_channels(batches[0])
    assert math.isnan(cols["p_sh_flex"][3]) and cols["t"][999] == pytest.approx(1.998)


def test_runtime_job_plans_locally_and_reports_every_reason() -> None:
    pj = runtime_job(job(1), MODEL, issued_at=0.0)  # type: ignore[arg-type]
    assert pj.session_id == "sess-1" and pj.duration >= 30.0
    ref = pj.job.reference
    assert ref.q.shape[1] == 2 and ref.t[-1] == pytest.approx(pj.duration, abs=0.011)
    bad_env = {**MACHINE_ENVELOPE, "elbow_max": 0.4}  # the step goes to 38 deg = 0.66 rad
    with pytest.raises(JobRejected, match="range of motion"):
        runtime_job(job(2, envelope=bad_env), MODEL, issued_at=0.0)  # type: ignore[arg-type]
    broken = step_spec()
    broken["path"]["kind"] = "teleport"
    with pytest.raises(JobRejected, match="trajectory spec invalid") as ei:
        runtime_job(job(3, trajectory=broken, mode="active-assistive"), MODEL, issued_at=0.0)  # type: ignore[arg-type]
    assert ei.value.job_id == "job-1"
    far = step_spec()
    far["path"]["target"] = [3.0, 0.5]  # 172 deg: beyond the machine
    with pytest.raises(JobRejected, match="machine_limit"):
        runtime_job(job(4, trajectory=far), MODEL, issued_at=0.0)  # type: ignore[arg-type]


def test_active_modes_map_to_the_runtime_modes() -> None:
    pj = runtime_job(job(1, mode="active-constrained"), MODEL, issued_at=0.0)  # type: ignore[arg-type]
    assert pj.job.mode.value == "active_constrained"


def test_controller_cache_hands_over_the_prepared_instance() -> None:
    built: list[str] = []

    def factory(name: str, model: Any, profile: Any) -> Any:
        built.append(name)
        return object()

    cache = ControllerCache(factory)
    cache.prepare("pid", MODEL, None)
    first = cache._ready
    assert cache("pid", MODEL, None) is first[2]  # type: ignore[index]
    assert built == ["pid"]
    cache("pid", MODEL, None)  # nothing prepared: built on the spot
    cache.prepare("pid", MODEL, None)
    cache("gpc", MODEL, None)  # another name: not the prepared one
    assert built == ["pid", "pid", "pid", "gpc"]


class _Conn:
    """A Connection stand-in that checks the spool holds each batch before it is sent."""

    def __init__(self, spool: Spool) -> None:
        self.spool = spool
        self.sent: list[bytes] = []
        self.closed = False

    async def send_bytes(self, data: bytes) -> None:
        held = {p for *_, p in self.spool.pending()}
        assert data in held, "a batch went out before it was committed to the spool"
        self.sent.append(data)


def test_uplink_spools_before_sending_and_caps_acks_at_what_was_sent(tmp_path: Path) -> None:
    async def scenario() -> None:
        ring = TelemetryRing(1024)
        spool = Spool(tmp_path / "s.db")
        ids = iter(range(1, 10**6))
        up = TelemetryUplink(ring, spool, lambda: next(ids), max_batch_samples=10)
        conn = _Conn(spool)
        task = asyncio.create_task(up.run(conn))  # type: ignore[arg-type]
        ring.expect("j", "s")
        for k in range(25):
            ring(_rec("running", "j", 0.01 * k))
        await asyncio.sleep(0.05)
        assert await up.spool_new() == 25
        for _ in range(100):
            if len(conn.sent) == 3:
                break
            await asyncio.sleep(0.01)
        assert [decode(p).seq_start for p in conn.sent] == [0, 10, 20]  # type: ignore[union-attr]
        assert not up.on_error(ErrorMsg(id=2, code="rejected", message="?", ref_id=12345))
        # the link goes down; more samples are spooled, not sent
        task.cancel()
        up.link_down()
        for k in range(25, 30):
            ring(_rec("running", "j", 0.01 * k))
        assert await up.spool_new() == 5 and len(conn.sent) == 3
        # an ack beyond anything sent deletes only what was sent
        up.on_ack(Ack(id=1, ref_id=2, session_id="s", through_seq=10**6), 0.0)
        await up.apply_acks()
        assert [r[1] for r in spool.pending("s")] == [25], "the unsent batch stays spooled"
        # a refusal of one of our batches (on a link): the session is not sent again this run
        conn2 = _Conn(spool)
        task = asyncio.create_task(up.run(conn2))  # type: ignore[arg-type]
        for _ in range(100):
            if conn2.sent:
                break
            await asyncio.sleep(0.01)
        b = decode(conn2.sent[0])
        assert b.seq_start == 25, "the replay after reconnecting"  # type: ignore[union-attr]
        assert up.on_error(ErrorMsg(id=3, code="rejected", message="not yours", ref_id=b.id))
        assert "s" in up.refused
        task.cancel()
        spool.close()

    asyncio.run(scenario())


def test_the_twin_takes_a_wall_clock_tick_that_follows_a_late_one() -> None:
    """A late tick integrates the twin to its start + dt; the next tick, on its deadline,
    begins before that: the twin applies it from its own time (less than dt of overlap), and
    still refuses a window entirely in the past."""
    from controller.hardware import make_hardware
    from controller.hardware.interface import ValveCommand

    hw = make_hardware("sim", seed=1)
    hw.configure()
    hw.activate()
    closed = ValveCommand(np.zeros(8))
    hw.read(0.0, 0.002)
    hw.write(0.0, 0.002, closed)
    hw.write(0.0031, 0.002, closed)  # late by 1.1 ms: twin now at 5.1 ms
    hw.write(0.004, 0.002, closed)  # on its deadline: overlaps 1.1 ms
    assert hw.t == pytest.approx(0.006)  # type: ignore[attr-defined]
    with pytest.raises(ValueError, match="before the twin's time"):
        hw.write(0.001, 0.002, closed)


def test_spool_high_water_mark_survives_acks_and_reopening(tmp_path: Path) -> None:
    sp = Spool(tmp_path / "s.db")
    assert sp.last_seq("s") == -1
    sp.append("s", 0, 10, b"a")
    sp.append("s", 10, 5, b"b")
    sp.append("s", 0, 10, b"a")  # a re-append never lowers it
    sp.ack("s", 14)
    assert sp.stats().batches == 0 and sp.last_seq("s") == 14
    sp.close()
    sp = Spool(tmp_path / "s.db")
    assert sp.last_seq("s") == 14 and sp.last_seq("other") == -1
    assert [r[1] for r in sp.pending("s", after=-1, limit=5)] == []
    sp.append("s", 15, 5, b"c")
    sp.append("s", 20, 5, b"d")
    assert [r[1] for r in sp.pending("s", after=15, limit=5)] == [20]
    sp.close()
