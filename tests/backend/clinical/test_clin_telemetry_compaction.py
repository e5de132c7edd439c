"""Telemetry ingest of small batches (the link's 50-sample batches): each fresh run is a small
chunk of its own, a run of small contiguous chunks is compacted into CHUNK_MAX chunks once it
holds CHUNK_MAX samples; replays after a compaction store nothing, gaps filled after a
compaction are stored, through_seq is the gap-free prefix, stored bytes per sample stay low,
and the chunks never overlap (random batches against a reference)."""

from __future__ import annotations

import itertools
import uuid
from typing import Any

import numpy as np
import pytest
from clinical_factories import started_session

from backend.telemetry.codec import SampleBlock
from backend.telemetry.repository import ChunkMeta, ChunkRepository
from backend.telemetry.service import CHUNK_MAX, load_block, store_batch
from backend.telemetry.synthetic import synthetic_session

B = 50  # samples per batch, as a controller sends every 0.1 s at 500 Hz


def _ramp(lo: int, hi: int) -> SampleBlock:
    """Samples lo .. hi - 1; values are a function of seq (a replay sends the same values)."""
    seq = np.arange(lo, hi)
    return SampleBlock(seq, seq / 500.0, {"q_shoulder": seq * 1e-3, "q_elbow": -seq * 2e-4})


def _chunks(db: Any, cid: uuid.UUID, sid: uuid.UUID) -> list[ChunkMeta]:
    chunks = ChunkRepository(db, cid).near(sid, 0, 10**9, 0)
    for a, b in itertools.pairwise(chunks):
        assert a.seq_end < b.seq_start, (a, b)  # never overlap
    return chunks


def _samples(db: Any, sid: uuid.UUID) -> int:
    from backend.models.clinical import TherapySession

    db.expire_all()
    return int(db.get(TherapySession, sid).telemetry_samples)


def test_small_batches_are_compacted_and_replays_after_it_store_nothing(
    app: Any, clients: Any
) -> None:
    sid, cid = started_session(app, clients)
    n = 3 * CHUNK_MAX + 700
    with app.state.db.writer() as db:
        results = [store_batch(db, sid, _ramp(k, min(k + B, n)), clinic_id=cid)
                   for k in range(0, n, B)]  # fmt: skip
        assert all(r.stored == r.received and r.duplicates == 0 for r in results)
        assert sum(r.chunks_extended for r in results) > 0  # compactions happened
        assert [r.through_seq for r in results] == [min(k + B, n) - 1 for k in range(0, n, B)]
        db.commit()
        chunks = _chunks(db, cid, sid)
        full = [c for c in chunks if c.n == CHUNK_MAX]
        assert len(full) == 3 and chunks[:3] == full
        assert sum(c.n for c in chunks[3:]) == n - 3 * CHUNK_MAX  # the tail: small chunks
        # a replay of everything after the compaction (a reconnect) stores nothing
        for k in range(0, n, B):
            r = store_batch(db, sid, _ramp(k, min(k + B, n)), clinic_id=cid)
            assert (r.stored, r.duplicates, r.chunks_created) == (0, r.received, 0)
        # ... nor does one straddling a full chunk and the small tail
        r = store_batch(db, sid, _ramp(3 * CHUNK_MAX - 100, 3 * CHUNK_MAX + 100), clinic_id=cid)
        assert r.stored == 0 and r.duplicates == 200
        db.commit()
        assert _chunks(db, cid, sid) == chunks
        assert _samples(db, sid) == n
        back = load_block(db, cid, sid)
    np.testing.assert_array_equal(back.seq, np.arange(n))
    np.testing.assert_allclose(back.values["q_shoulder"], np.arange(n) * 1e-3, atol=1e-5)


def test_a_gap_filled_after_compaction(app: Any, clients: Any) -> None:
    sid, cid = started_session(app, clients)
    n = 45 * B  # 2250 samples
    missing = range(20 * B, 21 * B)  # one batch lost, resent later
    with app.state.db.writer() as db:
        for k in range(0, n, B):
            if k != missing[0]:
                r = store_batch(db, sid, _ramp(k, k + B), clinic_id=cid)
        assert (r.through_seq, r.max_seq) == (missing[0] - 1, n - 1)
        assert all(c.n < CHUNK_MAX for c in _chunks(db, cid, sid))  # no run reached it
        # the gap is filled: the runs on both sides join and are compacted
        r = store_batch(db, sid, _ramp(missing[0] - 10, missing[-1] + 11), clinic_id=cid)
        assert (r.stored, r.duplicates) == (B, 20)
        assert (r.through_seq, r.max_seq) == (n - 1, n - 1)
        assert (r.chunks_created, r.chunks_extended) == (2, n // B - 1)
        sizes = [c.n for c in _chunks(db, cid, sid)]
        assert sizes == [CHUNK_MAX, n - CHUNK_MAX]
        # a gap inside a run that is already compacted on its right side
        m = 2 * CHUNK_MAX + 3 * B  # start a second region after a gap at n .. n + 2B
        for k in range(n + 2 * B, m + 2 * CHUNK_MAX, B):
            store_batch(db, sid, _ramp(k, k + B), clinic_id=cid)
        after = _chunks(db, cid, sid)
        assert any(c.n == CHUNK_MAX and c.seq_start == n + 2 * B for c in after)
        r = store_batch(db, sid, _ramp(n, n + 2 * B), clinic_id=cid)
        assert r.stored == 2 * B and r.through_seq == r.max_seq
        db.commit()
        _chunks(db, cid, sid)
        back = load_block(db, cid, sid)
        assert _samples(db, sid) == back.n == int(r.max_seq or 0) + 1
    np.testing.assert_array_equal(back.seq, np.arange(back.n))
    np.testing.assert_allclose(back.values["q_elbow"], -np.arange(back.n) * 2e-4, atol=1e-5)


def test_through_seq_with_random_batches_gaps_and_replays(app: Any, clients: Any) -> None:
    """Random batches (sizes 1..300, any order, replays, overlaps, some spanning several
    stored chunks and gaps) against a reference set of stored seqs."""
    sid, cid = started_session(app, clients)
    rng = np.random.default_rng(3)
    n = 6000
    have = np.zeros(n, dtype=bool)
    with app.state.db.writer() as db:
        for _ in range(150):
            lo = int(rng.integers(0, n - 1))
            hi = min(n, lo + int(rng.integers(1, 300 if rng.random() < 0.9 else 900)))
            r = store_batch(db, sid, _ramp(lo, hi), clinic_id=cid)
            assert r.stored == int((~have[lo:hi]).sum()), (lo, hi)
            have[lo:hi] = True
            first = int(np.argmax(have))
            gaps = np.flatnonzero(~have[first:])
            through = first + int(gaps[0]) - 1 if gaps.size else n - 1
            assert r.through_seq == through and r.max_seq == int(np.flatnonzero(have)[-1])
        r = store_batch(db, sid, _ramp(0, 5), clinic_id=cid, through=False)
        assert r.stored == int((~have[:5]).sum()) and (r.through_seq, r.max_seq) == (None, None)
        have[:5] = True
        db.commit()
        chunks = _chunks(db, cid, sid)
        assert sum(c.n for c in chunks) == int(have.sum()) == _samples(db, sid)
        back = load_block(db, cid, sid)
    np.testing.assert_array_equal(back.seq, np.flatnonzero(have))
    np.testing.assert_allclose(back.values["q_shoulder"], back.seq * 1e-3, atol=1e-5)


def test_bytes_per_sample_at_small_batches(app: Any, clients: Any) -> None:
    """60 s of realistic 500 Hz telemetry (wire dtypes: float32 channels) in 50-sample
    batches: at most 24 stored bytes per sample (blobs and plotting summaries), small tail
    included; every full chunk has its summary."""
    sid, cid = started_session(app, clients)
    full = synthetic_session(60.0, 500.0, seed=21)
    values = {k: v.astype(np.float32).astype(np.float64) for k, v in full.values.items()}
    with app.state.db.writer() as db:
        for k in range(0, full.n, B):
            sl = slice(k, k + B)
            part = SampleBlock(full.seq[sl], full.t[sl], {c: v[sl] for c, v in values.items()})
            store_batch(db, sid, part, clinic_id=cid, through=False)
        db.commit()
        chunks, samples, _, _, stored_bytes = ChunkRepository(db, cid).stats(sid)
        meta = ChunkRepository(db, cid).window_meta(sid, None, None)
    assert samples == full.n
    assert stored_bytes / samples <= 24.0, stored_bytes / samples
    assert all(bool(m[4]) == (m[3] == CHUNK_MAX) for m in meta)
    assert chunks < full.n // CHUNK_MAX + CHUNK_MAX // B


@pytest.mark.parametrize("robot", ["same", "other"])
def test_robot_check(app: Any, clients: Any, world: Any, robot: str) -> None:
    from backend.core.errors import NotFoundError
    from backend.models.clinical import TherapySession
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot

    sid, cid = started_session(app, clients)
    with app.state.db.writer() as db:
        r, _ = create_robot(db, cid, RobotCreate(serial=f"CMP-{robot}"))
        db.get(TherapySession, sid).robot_id = r.id
        db.commit()
        rid = r.id if robot == "same" else uuid.uuid4()
        if robot == "same":
            assert store_batch(db, sid, _ramp(0, 10), clinic_id=cid, robot_id=rid).stored == 10
        else:
            with pytest.raises(NotFoundError):
                store_batch(db, sid, _ramp(0, 10), clinic_id=cid, robot_id=rid)
        with pytest.raises(NotFoundError):  # another clinic's id
            store_batch(db, sid, _ramp(0, 10), clinic_id=world.b.id)
