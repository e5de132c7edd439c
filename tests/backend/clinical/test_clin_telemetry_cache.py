"""The byte-bounded LRUs of backend.telemetry.chunk_cache and the paths that use them: bounded
memory, same window answers cached or not (a chunk missing channels, a growing session whose
small chunks are compacted), compaction from recent samples byte-identical to decoding."""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np
from clinical_factories import started_session

from backend.telemetry.chunk_cache import ColumnCache, decoded_columns
from backend.telemetry.service import CHUNK_MAX, load_block, query_window, store_batch
from backend.telemetry.synthetic import synthetic_session


def test_cache_is_bounded_in_bytes_and_evicts_least_recently_used() -> None:
    cache = ColumnCache(max_bytes=5 * 8 * 100)  # five 100-sample columns
    ids = [uuid.uuid4() for _ in range(4)]
    for i in ids[:2]:
        cache.put_chunk(i, {"t": np.zeros(100), "q_elbow": np.ones(100)})
    assert cache.bytes == 4 * 800 and len(cache) == 4
    assert cache.get_chunk(ids[0], ("t", "q_elbow")) is not None  # ids[0] now most recent
    cache.put_chunk(ids[2], {"t": np.zeros(100), "q_elbow": np.ones(100), "q_shoulder": None})
    assert cache.bytes <= cache.max_bytes
    assert cache.get_chunk(ids[1], ("t",)) is None  # the least recently used went first
    got = cache.get_chunk(ids[2], ("t", "q_shoulder"))
    assert got is not None and got[1] is None  # "not stored in that chunk" is remembered
    assert cache.get_chunk(ids[2], ("t", "p_sh_flex")) is None  # all columns or nothing
    col = cache.get_chunk(ids[0], ("q_elbow",))
    assert col is not None and col[0] is not None and not col[0].flags.writeable
    for k in range(50):
        cache.put_chunk(uuid.uuid4(), {"t": np.zeros(100 + k)})
        assert cache.bytes <= cache.max_bytes


def _store(app: Any, sid: uuid.UUID, cid: uuid.UUID, block: Any, batch: int) -> None:
    with app.state.db.writer() as db:
        pos = np.arange(block.n)
        for k in range(0, block.n, batch):
            part = block.select((pos >= k) & (pos < k + batch))
            store_batch(db, sid, part, clinic_id=cid)
        db.commit()


def _reference(app: Any, cid: uuid.UUID, sid: uuid.UUID, names: list[str], **window: Any) -> Any:
    """The window computed from load_block (the uncached path)."""
    with app.state.db.reader() as db:
        return load_block(db, cid, sid, names, window.get("t_from"), window.get("t_to"))


def test_cached_window_equals_the_decoded_one_while_the_session_grows(
    app: Any, clients: Any
) -> None:
    sid, cid = started_session(app, clients)
    full = synthetic_session(24.0, seed=21)  # 12 000 samples
    full.values["p_sh_flex"][: CHUNK_MAX + 100] = np.nan  # not measured in the first chunk
    names = ["q_elbow", "p_sh_flex", "q_shoulder"]
    decoded_columns.clear()
    stored = 0
    for upto, window in ((5000, {}), (9000, {"t_from": 3.3, "t_to": 15.0}), (12000, {})):
        _store(app, sid, cid, full.select((full.seq >= stored) & (full.seq < upto)), 250)
        stored = upto
        for _ in range(2):  # the second call reads the full chunks from the cache
            with app.state.db.reader() as db:
                w = query_window(db, cid, sid, channels=names, max_points=20_000, **window)
            ref = _reference(app, cid, sid, names, **window)
            assert w.samples == ref.n == (upto if not window else w.samples)
            for ch in w.channels:
                v = ref.values[ch.name]
                ok = np.isfinite(v)
                assert ch.downsampled is False
                np.testing.assert_array_equal(np.asarray(ch.v), v[ok])
                np.testing.assert_allclose(np.asarray(ch.t), ref.t[ok], atol=1e-6)
    assert decoded_columns.hits > 0
    # the tail's small chunks are cached too, and forgotten when ingest compacts them
    from backend.telemetry.repository import ChunkRepository

    with app.state.db.reader() as db:
        meta = ChunkRepository(db, cid).window_meta(sid, None, None)
    small = [m[0] for m in meta if int(m[3]) < CHUNK_MAX]
    assert small and all(decoded_columns.get_chunk(i, ("t",)) is not None for i in small)
    more = synthetic_session(30.0, seed=21)  # 3000 more samples after the 12 000 stored
    _store(app, sid, cid, more.select(more.seq >= stored), 250)
    assert all(decoded_columns.get_chunk(i, ("t",)) is None for i in small)
    with app.state.db.reader() as db:
        w = query_window(db, cid, sid, channels=names, max_points=20_000)
    assert w.samples == more.n
    decoded_columns.clear()


def test_compaction_from_recent_small_chunks_stores_what_decoding_them_would(
    app: Any, clients: Any
) -> None:
    """Compaction takes this process's recent small chunks from recent_small instead of
    decoding them: the full chunks are byte-identical to the ones built from decoded blobs."""
    from sqlalchemy import text

    from backend.telemetry.chunk_cache import recent_small

    full = synthetic_session(12.0, seed=22)  # 6000 samples: 2 full chunks + a tail
    full.values["p_sh_flex"][1000:1300] = np.nan  # a channel not measured in some batches
    full.values["qd_elbow"][3000:] = np.nan
    sessions = []
    for use_cache in (True, False):
        hits = recent_small.hits
        sid, cid = started_session(app, clients)
        sessions.append(sid)
        pos = np.arange(full.n)
        for k in range(0, full.n, 300):
            if not use_cache:
                recent_small.clear()
            with app.state.db.writer() as db:
                store_batch(db, sid, full.select((pos >= k) & (pos < k + 300)), clinic_id=cid)
                db.commit()
        assert (recent_small.hits > hits) == use_cache
    blobs = []
    with app.state.db.reader() as db:
        for sid in sessions:
            key = sid.hex if app.state.db.engine.dialect.name == "sqlite" else sid
            rows = db.execute(
                text("SELECT seq_start, n, blob, summary FROM telemetry_chunks"
                     " WHERE session_id = :s ORDER BY seq_start"), {"s": key}
            ).all()  # fmt: skip
            blobs.append([(r[0], r[1], bytes(r[2]), r[3] and bytes(r[3])) for r in rows])
        a = load_block(db, cid, sessions[0])
        b = load_block(db, cid, sessions[1])
    ns = [r[1] for r in blobs[0]]
    assert ns[:2] == [CHUNK_MAX, CHUNK_MAX] and sum(ns) == full.n and len(ns) > 3
    assert blobs[0] == blobs[1]
    np.testing.assert_array_equal(a.seq, b.seq)
    for k, v in a.values.items():
        np.testing.assert_array_equal(v, b.values[k], err_msg=k)
