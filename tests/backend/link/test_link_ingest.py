"""Telemetry over the link: stored idempotently, acknowledged only after the commit, replays
store nothing twice, gaps acknowledge the contiguous prefix only."""

from __future__ import annotations

from typing import Any

import pytest

from backend.link.fake_robot import telemetry_batch
from backend.link.ingest import Coverage
from controller.protocol import Ack, ErrorMsg, Heartbeat, SpoolStatus

pytestmark = pytest.mark.timeout(90)


def _running(lw: Any, **kw: Any) -> tuple[Any, Any, dict[str, Any]]:
    r = lw.robot()
    f = lw.fake(r, **kw)
    s = lw.session(r)
    assert lw.clients.a_therapist.post(f"/api/v1/sessions/{s['id']}/start").status_code == 200
    return r, f, s


def test_coverage_contiguous_prefix() -> None:
    c = Coverage(100)
    assert c.through() == 99
    c.add(200, 299)
    assert c.through() == 99  # a gap: nothing past it is acknowledged
    c.add(100, 149)
    assert c.through() == 149
    c.add(150, 199)
    assert c.through() == 299
    c.add(120, 180)  # a replay inside
    assert c.through() == 299 and c.intervals == [[100, 299]]


def test_ingest_ack_replay_and_gap(lw: Any) -> None:
    _, f, s = _running(lw)
    sid = s["id"]
    b1 = telemetry_batch(f.next_id(), sid, 0, 250)
    f.send(b1)
    ack = f.expect(Ack, ref_id=b1.id)
    assert ack.through_seq == 249 and ack.session_id == sid
    assert lw.samples(sid) == 250
    # a batch after a gap is stored, but the ack stays at the contiguous prefix
    b3 = telemetry_batch(f.next_id(), sid, 500, 250)
    f.send(b3)
    assert f.expect(Ack, ref_id=b3.id).through_seq == 249
    assert lw.samples(sid) == 500
    b2 = telemetry_batch(f.next_id(), sid, 250, 250)
    f.send(b2)
    assert f.expect(Ack, ref_id=b2.id).through_seq == 749
    # replay everything byte for byte (old ids too): nothing is stored twice, acks again
    for b in (b1, b2, b3):
        f.send(b)
        f.expect(Ack, ref_id=b.id)
    assert lw.samples(sid) == 750
    # overlapping batch: only the new part is stored
    f.send(telemetry_batch(f.next_id(), sid, 700, 100))
    assert f.expect(Ack).through_seq == 799
    assert lw.samples(sid) == 800


def test_replay_after_reconnect_with_spool_status(lw: Any) -> None:
    from link_helpers import wait_until

    r, f, s = _running(lw)
    sid = s["id"]
    batches = [telemetry_batch(f.next_id(), sid, k * 100, 100) for k in range(6)]
    for b in batches[:3]:
        f.send(b)
    f.expect(Ack, ref_id=batches[2].id)
    f.kill()  # the controller dies; the session is aborted, the data stays
    wait_until(lambda: lw.status(sid) == "aborted", what="aborted")
    assert lw.samples(sid) == 300
    # it comes back with batches 1..5 still spooled (batch 1's ack was lost, say)
    g = lw.fake(r, spool=[SpoolStatus(session_id=sid, first_unacked_seq=100, last_seq=599)])
    for b in batches[1:]:
        g.send(b)
    acks = [g.expect(Ack, ref_id=b.id) for b in batches[1:]]
    assert acks[-1].through_seq == 599
    assert lw.samples(sid) == 600  # 100% of the samples, none twice


def test_ack_matches_a_batch_whose_reserved_id_was_overtaken(lw: Any) -> None:
    _, f, s = _running(lw)
    b = telemetry_batch(f.next_id(), s["id"], 0, 100)
    f.send(Heartbeat(id=f.robot.next_id(), seq=99, t_sent=0.0))  # as the fake's own beat may
    f.send(b)
    assert f.wire_id(b.id) != b.id
    assert f.expect(Ack, ref_id=b.id).through_seq == 99
    assert lw.samples(s["id"]) == 100


def test_no_ack_without_commit(lw: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    import backend.link.ingest as ingest

    _, f, s = _running(lw)
    sid = s["id"]
    real = ingest.store_batch

    def failing(db: Any, *a: Any, **k: Any) -> Any:
        real(db, *a, **k)  # stored in the transaction...
        raise RuntimeError("disk full")  # ...which then fails

    monkeypatch.setattr(ingest, "store_batch", failing)
    b = telemetry_batch(f.next_id(), sid, 0, 100)
    f.send(b)
    err = f.expect(ErrorMsg, ref_id=b.id)
    assert err.code == "internal"
    assert not [m for _, m in f.received if isinstance(m, Ack) and m.ref_id == f.wire_id(b.id)]
    assert lw.samples(sid) == 0
    monkeypatch.setattr(ingest, "store_batch", real)
    f.send(b)  # the controller retries the spooled batch
    assert f.expect(Ack, ref_id=b.id).through_seq == 99
    assert lw.samples(sid) == 100


def test_batches_for_foreign_sessions_are_rejected(lw: Any) -> None:
    _, f, s = _running(lw)
    other = lw.robot()
    s2 = lw.session(other)
    b = telemetry_batch(f.next_id(), s2["id"], 0, 10)
    f.send(b)
    err = f.expect(ErrorMsg, ref_id=b.id)
    assert err.code == "rejected"
    bad = telemetry_batch(f.next_id(), "not-a-session", 0, 10)
    f.send(bad)
    assert f.expect(ErrorMsg, ref_id=bad.id).code == "rejected"
    ok = telemetry_batch(f.next_id(), s["id"], 0, 10)
    f.send(ok)
    assert f.expect(Ack, ref_id=ok.id).through_seq == 9


def _bare_ingest(tmp_path: Any, serial: str) -> tuple[Any, str, list[int], list[Any], Any]:
    """An Ingestor of one robot and session over a fake store (records the samples of each
    transaction) and a fake link (records what is sent): (database, session id, stored,
    sent, make(**kw) -> Ingestor)."""
    import uuid

    from backend.core.db import Database
    from backend.link.ingest import Ingestor, _Outcome
    from backend.link.mapping import RobotRef

    database = Database(f"sqlite:///{tmp_path / (serial + '.db')}")
    robot = RobotRef(uuid.uuid4(), uuid.uuid4(), serial)
    sid = str(uuid.uuid4())
    stored: list[int] = []
    sent: list[Any] = []

    def store(db: Any, ref: Any, groups: dict[str, list[Any]]) -> dict[str, Any]:
        stored.append(sum(b.n for b in groups[sid]))
        return {sid: _Outcome(True, stored=stored[-1])}

    async def send(build: Any) -> None:
        sent.append(build(0))

    async def run_db(fn: Any, *a: Any) -> Any:
        return fn(*a)

    def make(**kw: Any) -> Ingestor:
        return Ingestor(database, robot, send, run_db, store=store, **kw)

    return database, sid, stored, sent, make


def test_ingest_waits_for_the_sqlite_write_turn(tmp_path: Any) -> None:
    """The worker queues for the database's write turn (awaited, no thread held) before it
    stores: while another writer holds the turn nothing is stored, then it is, and acked."""
    import asyncio

    database, sid, stored, sent, make = _bare_ingest(tmp_path, "TURN-1")

    async def scenario() -> None:
        ing = make()
        assert await database.acquire_turn()  # another writer holds the turn
        worker = asyncio.create_task(ing.run())
        ing.submit(telemetry_batch(1, sid, 0, 50))
        for _ in range(20):
            await asyncio.sleep(0.01)
        assert stored == [] and sent == []
        database.release_turn()
        for _ in range(500):
            if sent:
                break
            await asyncio.sleep(0.01)
        worker.cancel()
        assert stored == [50]
        assert isinstance(sent[0], Ack) and sent[0].through_seq == 49

    try:
        asyncio.run(scenario())
    finally:
        database.dispose()


def test_batches_arriving_within_the_gather_window_share_one_transaction(tmp_path: Any) -> None:
    """A robot's batches that arrive within ``gather_s`` of the first are stored in one
    transaction (the link's default groups a controller's 0.1-s batches), then all acked."""
    import asyncio

    from backend.link.config import LinkSettings

    assert LinkSettings().ingest_gather_s >= 0.3  # several 0.1-s batches per transaction
    database, sid, stored, sent, make = _bare_ingest(tmp_path, "GATHER-1")

    async def scenario() -> None:
        ing = make(gather_s=0.3)
        worker = asyncio.create_task(ing.run())
        for k in range(3):  # a controller's rhythm: a batch every 0.05 s here
            ing.submit(telemetry_batch(k + 1, sid, 50 * k, 50))
            await asyncio.sleep(0.05)
        for _ in range(500):
            if len(sent) == 3:
                break
            await asyncio.sleep(0.01)
        worker.cancel()
        assert stored == [150]  # one transaction; without the window: [50, 50, 50]
        assert [m.through_seq for m in sent] == [149, 149, 149]

    try:
        asyncio.run(scenario())
    finally:
        database.dispose()
