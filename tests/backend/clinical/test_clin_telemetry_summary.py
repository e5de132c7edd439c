"""Per-chunk plotting summaries (backend.telemetry.summary): exact per-bucket extremes, the
long-window query path that reads them instead of the full-rate data, chunks stored before
summaries existed, and the 0004 migration."""

from __future__ import annotations

import uuid
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from clinical_factories import started_session
from sqlalchemy import text

from backend.telemetry.codec import CodecError, SampleBlock, decode_chunk, encode_chunk
from backend.telemetry.service import (
    CHUNK_MAX,
    SUMMARY_FROM,
    load_block,
    query_window,
    store_batch,
)
from backend.telemetry.summary import (
    BUCKET,
    decode_summaries,
    decode_summary,
    encode_summary,
    points,
    summarise,
)
from backend.telemetry.synthetic import synthetic_session


def _block(n: int, seed: int = 1) -> SampleBlock:
    b = synthetic_session(n / 500.0, seed=seed)
    return b.select(np.arange(b.n) < n)


def test_summary_holds_the_exact_extremes_of_every_bucket() -> None:
    b = _block(1000)  # 7 full buckets and a short one
    b.values["p_sh_flex"][:BUCKET] = np.nan  # first bucket: not measured
    b.values["p_sh_flex"][BUCKET + 3] = np.nan
    dec = decode_chunk(encode_chunk(b))  # what a full decode of the chunk gives
    s = decode_summary(encode_summary(b))
    assert s.names == tuple(sorted(dec.values, key=list(dec.values).index))
    for name in ("q_elbow", "p_sh_flex"):
        r = s.channel(name)
        v = dec.values[name]
        for k in range(-(-b.n // BUCKET)):
            sl = slice(k * BUCKET, min((k + 1) * BUCKET, b.n))
            vb, tb = v[sl], dec.t[sl]
            ok_ = np.isfinite(vb)
            assert r[4, k] == ok_.sum()
            if not ok_.any():
                continue
            q = 1e-5 if name == "q_elbow" else 10.0
            i, j = np.nanargmin(vb), np.nanargmax(vb)
            assert r[1, k] * q == pytest.approx(vb[i], abs=1e-12)
            assert r[3, k] * q == pytest.approx(vb[j], abs=1e-12)
            assert r[0, k] * 1e-6 == pytest.approx(tb[i], abs=1e-12)
            assert r[2, k] * 1e-6 == pytest.approx(tb[j], abs=1e-12)
    assert s.channel("p_sh_flex")[4, 0] == 0
    # encode/decode equals the in-memory summary; a batch decode equals single ones
    same = summarise(dec)
    np.testing.assert_array_equal(same.rows, s.rows)
    other = _block(700, seed=3)
    blobs = [encode_summary(b), encode_summary(other), encode_summary(b)]
    many = decode_summaries(blobs, ["q_elbow", "q_shoulder"])
    assert [m.names for m in many] == [("q_shoulder", "q_elbow")] * 3
    one = decode_summary(blobs[0], ["q_elbow", "q_shoulder"])
    np.testing.assert_array_equal(many[2].rows, one.rows)
    direct = summarise(decode_chunk(encode_chunk(other))).select(["q_shoulder", "q_elbow"])
    np.testing.assert_array_equal(many[1].rows, direct.rows)


def test_points_are_in_time_order_and_keep_spikes() -> None:
    b = _block(2048)
    b.values["q_elbow"][777] = 2.5
    b.values["q_elbow"][1500] = -1.5
    t, v, lo, hi = points("q_elbow", [summarise(b)])  # type: ignore[misc]
    assert bool(np.all(np.diff(t) > 0))
    assert 2.5 in np.round(v, 5) and -1.5 in np.round(v, 5)
    assert (lo, hi) == (pytest.approx(-1.5), pytest.approx(2.5))
    assert t.shape[0] <= 2 * 16
    only = SampleBlock(b.seq, b.t, {"q_shoulder": b.values["q_shoulder"]})
    assert points("q_elbow", [summarise(only)]) is None  # not in the chunk


def test_corrupt_summary_is_refused() -> None:
    blob = encode_summary(_block(300))
    for bad in (b"", b"XXXX" + blob[4:], blob[:-5]):
        with pytest.raises(CodecError):
            decode_summary(bad)


def test_long_window_reads_summaries_with_exact_ends_and_extremes(app: Any, clients: Any) -> None:
    sid, cid = started_session(app, clients)
    full = synthetic_session(120.0, seed=11)  # 60 000 samples, 30 chunks
    full.values["q_elbow"][33_333] = 2.6  # a one-sample spike in an interior chunk
    full.values["p_sh_flex"][40_000:41_000] = np.nan
    with app.state.db.writer() as db:
        for k in range(0, full.n, 250):  # robot-sized batches: chunks grow by merging
            store_batch(db, sid, full.select((full.seq >= k) & (full.seq < k + 250)),
                        clinic_id=cid)  # fmt: skip
        db.commit()
    names = ["q_elbow", "p_sh_flex", "q_shoulder"]
    with app.state.db.reader() as db:
        ref = load_block(db, cid, sid, names)
        for t_from, t_to in ((None, None), (13.37, 101.5)):
            w = query_window(
                db, cid, sid, channels=names, t_from=t_from, t_to=t_to, max_points=200
            )  # fmt: skip (200 * BUCKET < samples)
            keep = np.ones(ref.n, bool)
            if t_from is not None:
                keep = (ref.t >= t_from) & (ref.t <= t_to)
            assert w.samples == int(keep.sum())
            for ch in w.channels:
                v, t = ref.values[ch.name][keep], ref.t[keep]
                fin = np.isfinite(v)
                assert ch.downsampled and 3 <= len(ch.t) <= 200
                assert ch.min == pytest.approx(float(np.nanmin(v)), abs=1e-12)
                assert ch.max == pytest.approx(float(np.nanmax(v)), abs=1e-12)
                assert ch.t[0] == pytest.approx(float(t[fin][0]), abs=1e-6)
                assert ch.t[-1] == pytest.approx(float(t[fin][-1]), abs=1e-6)
                assert ch.v[0] == pytest.approx(float(v[fin][0]), abs=1e-12)
                assert bool(np.all(np.diff(ch.t) > 0))
                # every kept point is a real sample of the window
                idx = np.searchsorted(t, np.asarray(ch.t) - 1e-6)
                np.testing.assert_allclose(t[np.minimum(idx, t.size - 1)], ch.t, atol=1e-6)
            elbow = next(c for c in w.channels if c.name == "q_elbow")
            assert max(elbow.v) == pytest.approx(2.6, abs=1e-5) == elbow.max
        # a short window still decodes the full-rate data (at most max_points, exact samples)
        short = query_window(db, cid, sid, channels=["q_elbow"], t_from=10.0, t_to=10.5,
                             max_points=1000)  # fmt: skip
        assert short.channels[0].downsampled is False and short.samples == 251


def test_running_session_window_above_half_bucket_per_point_reads_summaries(
    app: Any, clients: Any
) -> None:
    """A running session's window of more than SUMMARY_FROM * max_points samples (but under
    BUCKET * max_points) is plotted from the summaries: still max_points points (the buckets'
    extremes are more than that), each a real sample, exact min/max, the tail's small chunks
    (no summary yet) included, and one-sample spikes are plotted."""
    sid, cid = started_session(app, clients)
    full = synthetic_session(60.0, seed=13)  # 30 000 samples: 14 full chunks + a small tail
    full.values["q_shoulder"][12_345] = 1.9  # one-sample spikes, in a full chunk and the tail
    full.values["q_shoulder"][29_800] = -1.9
    with app.state.db.writer() as db:
        for k in range(0, full.n, 250):
            store_batch(db, sid, full.select((full.seq >= k) & (full.seq < k + 250)),
                        clinic_id=cid)  # fmt: skip
        db.commit()
    max_points = 400
    assert SUMMARY_FROM * max_points < full.n < BUCKET * max_points
    with app.state.db.reader() as db:
        ref = load_block(db, cid, sid, ["q_shoulder"])
        w = query_window(db, cid, sid, channels=["q_shoulder"], max_points=max_points)
    ch = w.channels[0]
    v, t = ref.values["q_shoulder"], ref.t
    assert w.samples == full.n and ch.downsampled and len(ch.t) == max_points
    assert (ch.min, ch.max) == (
        pytest.approx(float(v.min()), abs=1e-12),
        pytest.approx(float(v.max()), abs=1e-12),
    )
    assert ch.t[0] == pytest.approx(float(t[0]), abs=1e-6)
    assert ch.t[-1] == pytest.approx(float(t[-1]), abs=1e-6)
    idx = np.searchsorted(t, np.asarray(ch.t) - 1e-6)
    np.testing.assert_allclose(v[idx], ch.v, atol=1e-12)  # every point is a real sample
    assert max(ch.v) == pytest.approx(1.9, abs=1e-5)  # the one-sample spike is plotted
    assert min(ch.v) == pytest.approx(-1.9, abs=1e-5)


def test_chunks_without_summary_are_decoded(app: Any, clients: Any) -> None:
    """Chunks stored before revision 0004 have no summary: the long-window path decodes them
    and answers the same as with summaries."""
    sid, cid = started_session(app, clients)
    full = synthetic_session(40.0, seed=12)  # 20 000 samples
    with app.state.db.writer() as db:
        store_batch(db, sid, full, clinic_id=cid)
        db.commit()
    with app.state.db.reader() as db:
        before = query_window(db, cid, sid, channels=["q_shoulder"], max_points=50)
    with app.state.db.writer() as db:
        n = db.execute(
            text("UPDATE telemetry_chunks SET summary = NULL WHERE session_id = :s"),
            {"s": sid.hex if app.state.db.engine.dialect.name == "sqlite" else sid},
        ).rowcount
        db.commit()
    assert n == -(-full.n // CHUNK_MAX)
    with app.state.db.reader() as db:
        after = query_window(db, cid, sid, channels=["q_shoulder"], max_points=50)
    assert after.samples == before.samples == full.n
    a, b = after.channels[0], before.channels[0]
    assert (a.t, a.v, a.min, a.max) == (b.t, b.v, b.min, b.max)


def test_migration_0004_adds_summary_and_reported_config(tmp_path: Path) -> None:
    from backend.core.db import make_engine
    from backend.core.migrate import upgrade

    url = f"sqlite:///{tmp_path / 'm.db'}"
    upgrade(url, "0003_reports")
    engine = make_engine(url)
    cid, rid = uuid.uuid4().hex, uuid.uuid4().hex
    with engine.begin() as conn:
        conn.execute(
            text("INSERT INTO clinics (id, name, created_at, updated_at) "
                 "VALUES (:i, 'C', '2026-01-01', '2026-01-01')"), {"i": cid}
        )  # fmt: skip
        conn.execute(
            text("INSERT INTO robots (id, clinic_id, serial, name, config_version, calibration,"
                 " status, created_at, updated_at) VALUES (:i, :c, 'R-1', '', '2022.1', '{}',"
                 " 'offline', '2026-01-01', '2026-01-01')"), {"i": rid, "c": cid}
        )  # fmt: skip
    engine.dispose()
    upgrade(url)
    engine = make_engine(url)
    with engine.connect() as conn:
        cols = {r[1] for r in conn.execute(text("PRAGMA table_info(telemetry_chunks)"))}
        assert "summary" in cols
        row = conn.execute(text("SELECT config_version, reported_config_version FROM robots")).one()
        assert tuple(row) == ("pneumarm-2022", None)
    engine.dispose()
