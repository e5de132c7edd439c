"""Telemetry ingest (:func:`store_batch`) and time-window queries with LTTB downsampling
(:func:`query_window`). Services never commit.

Storage invariants (``backend.models.clinical.TelemetryChunk``):

- a session's chunks never overlap in ``seq``: ``[seq_start, seq_end]`` belongs to one chunk,
  and a sample whose ``seq`` falls in a stored range counts as already stored (replays after a
  reconnect may resend overlapping batches: they are dropped, never duplicated);
- each fresh run of a batch is written as a chunk of its own, encoded once (O(batch): the
  chunk before it is never decoded and re-encoded). A run of contiguous small chunks (fewer
  than :data:`CHUNK_MAX` samples each; next ``seq``, no long time gap) is compacted into
  chunks of :data:`CHUNK_MAX` samples as soon as it holds that many: decoded once, encoded
  once, and only full chunks get their plotting summary. Every sample is thus encoded about
  twice in all whatever the batch size (the robot sends ~50 samples every 0.1 s; the link
  gathers ~0.5 s of them per call): once into a small *one-frame* chunk (all channels in one
  compressed frame, :mod:`backend.telemetry.codec`: one compressor call per batch), once into
  its full chunk (a frame per channel, for queries that read few channels). Only the
  last < CHUNK_MAX samples of a run stay in small chunks, and larger batches are split into
  chunks of :data:`CHUNK_MAX` samples. A batch that arrives early (after a gap) gets its own
  chunk, and the missing batch fills the gap when it comes (then joining the runs on both
  sides, compacted if they reach CHUNK_MAX);
- ``through_seq`` (the gap-free prefix from the first stored seq) is computed by the database
  in one statement; the link skips it (``through=False``: it acknowledges from its own
  coverage);
- the ingest statements are SQLAlchemy Core, built once (:mod:`backend.telemetry.repository`):
  per batch one session lookup (row lock), one chunk-metadata query, one insert and one
  counter update; everything is checked and encoded before the first write.

Ingest per session is serialised by a row lock on the session (PostgreSQL; SQLite writers are
serialised by ``BEGIN IMMEDIATE``).
"""

from __future__ import annotations

import uuid
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.core.errors import ConflictError, NotFoundError
from backend.models.clinical import TherapySession
from backend.sessions.repository import SessionRepository
from backend.sessions.state import TERMINAL, SessionStatus
from backend.telemetry.channels import CHANNEL_BY_ID, CHANNEL_BY_NAME
from backend.telemetry.chunk_cache import Column, decoded_columns, recent_small
from backend.telemetry.codec import (
    FloatArray,
    SampleBlock,
    blob_version,
    decode_chunk,
    encode_chunk,
)
from backend.telemetry.lttb import lttb_indices
from backend.telemetry.metrics import SUMMARY_CHANNELS, session_summary
from backend.telemetry.repository import ChunkMeta, ChunkRepository
from backend.telemetry.summary import (
    BUCKET,
    ChunkSummary,
    decode_summaries,
    decode_summary,
    encode_summary,
    points,
)
from backend.telemetry.summary import summarise as summarise_block

__all__ = [
    "CHUNK_MAX",
    "ChannelSeries",
    "IngestResult",
    "Window",
    "load_block",
    "query_window",
    "store_batch",
    "summarise_session",
    "warm_up",
]

CHUNK_MAX = 2048  # samples per chunk (about 4 s at 500 Hz)
# a window of more than SUMMARY_FROM * max_points samples is plotted from the summaries: each
# bucket gives its min and its max, so LTTB still gets at least max_points points to choose from
SUMMARY_FROM = BUCKET // 2
MERGE_MAX_GAP_S = 2.0  # a batch more than this after the previous chunk starts a new chunk
_Meta = tuple[uuid.UUID, float, float, int, bool]  # ChunkRepository.window_meta's rows


@dataclass(frozen=True, slots=True)
class IngestResult:
    """``received`` samples, of which ``stored`` were new and ``duplicates`` already stored;
    ``chunks_created``: chunks written; ``chunks_extended``: small chunks compacted into
    them (deleted); ``through_seq``: every seq from the session's first stored one up to
    this is stored (no gap), what a controller may consider acknowledged; ``max_seq``: the
    highest stored seq (both None with ``through=False``)."""

    received: int
    stored: int
    duplicates: int
    chunks_created: int
    chunks_extended: int
    through_seq: int | None
    max_seq: int | None


def _mask(names: Sequence[str]) -> int:
    m = 0
    for name in names:
        m |= 1 << CHANNEL_BY_NAME[name].id
    return m


def _present(block: SampleBlock) -> SampleBlock:
    """Drop channels that are NaN for every sample (not measured)."""
    if not block.values or block.n == 0:
        return block
    names = list(block.values)
    stacked = np.stack([block.values[k] for k in names])
    absent = [bool(a) for a in np.asarray(np.isnan(stacked).all(axis=1))]
    if not any(absent):
        return block
    keep = {k: block.values[k] for k, a in zip(names, absent, strict=True) if not a}
    return SampleBlock(block.seq, block.t, keep)


def _normalise(block: SampleBlock) -> SampleBlock:
    """Sort by seq and drop repeated seqs within the batch (first occurrence kept)."""
    _, first = np.unique(block.seq, return_index=True)
    if first.shape[0] == block.n and bool(np.all(np.diff(block.seq) > 0)):
        return block
    idx = np.sort(first)
    idx = idx[np.argsort(block.seq[idx], kind="stable")]
    return SampleBlock(block.seq[idx], block.t[idx], {k: v[idx] for k, v in block.values.items()})


def _aligned(blocks: list[SampleBlock]) -> list[SampleBlock]:
    """The blocks with the union of their channels (NaN = not measured where one lacks it);
    new blocks where a channel is added (a caller's batch is never modified)."""
    names: set[str] = set().union(*(b.values for b in blocks))
    out = []
    for b in blocks:
        missing = names - set(b.values)
        if missing:
            b = SampleBlock(b.seq, b.t, {**b.values, **{k: np.full(b.n, np.nan) for k in missing}})
        out.append(b)
    return out


def _row(block: SampleBlock, *, summary: bool) -> dict[str, Any]:
    """The columns of a new chunk holding ``block`` (validated; channels NaN throughout are
    dropped). A full chunk (``summary``) gets a compressed frame per channel, so that a query
    decodes only its channels; a small one, compacted soon, one frame for all (one
    compressor call)."""
    block = _present(block)
    chunk_id = uuid.uuid4()
    if not summary:  # a small chunk: compacted soon, from these samples (see recent_small)
        recent_small.put_chunk(
            chunk_id,
            {"seq": block.seq.copy(), "t": block.t.copy()}
            | {k: v.copy() for k, v in block.values.items()},
        )
    blob = encode_chunk(block, one_frame=not summary, checked=True)
    return {
        "id": chunk_id,
        "seq_start": int(block.seq[0]),
        "seq_end": int(block.seq[-1]),
        "t_start": float(block.t.min()),
        "t_end": float(block.t.max()),
        "n": block.n,
        "codec": blob_version(blob),  # 2 for a one-frame blob, 1 for a per-channel one
        "channels": _mask(list(block.values)),
        "blob": blob,
        "summary": encode_summary(block) if summary else None,
    }


def _slice(block: SampleBlock, a: int, b: int) -> SampleBlock:
    if a == 0 and b >= block.n:
        return block
    return SampleBlock(block.seq[a:b], block.t[a:b], {k: v[a:b] for k, v in block.values.items()})


def _columns_of_mask(mask: int) -> tuple[str, ...]:
    """``("seq", "t", *data channels)`` of a chunk's channel bit mask."""
    return ("seq", "t", *(c.name for i, c in CHANNEL_BY_ID.items() if i > 1 and mask >> i & 1))


def _recent(chunk: ChunkMeta) -> SampleBlock | None:
    """A small chunk's samples from :data:`recent_small` (None if not there)."""
    names = _columns_of_mask(chunk.channels)
    got = recent_small.get_chunk(chunk.id, names)
    if got is None:
        return None
    seq, t, *values = got
    assert seq is not None and t is not None
    return SampleBlock(
        seq, t, {k: v for k, v in zip(names[2:], values, strict=True) if v is not None}
    )


def _block_of(it: _Item, blobs: dict[uuid.UUID, bytes | None]) -> SampleBlock:
    """The samples of a run item: the batch's part, a small chunk this process wrote lately,
    or a stored chunk decoded."""
    if it.block is not None:
        return it.block
    if it.chunk is not None:
        got = _recent(it.chunk)
        if got is not None:
            return got
    blob = blobs.get(it.chunk.id) if it.chunk is not None else None
    if blob is None:  # deleted under us: the session row lock makes this impossible
        raise RuntimeError("a telemetry chunk vanished during ingest")
    return decode_chunk(blob)


@dataclass(frozen=True, slots=True)
class _Item:
    """A stored chunk (``block`` None) or a part of the batch to store, in seq order."""

    seq_start: int
    seq_end: int
    t_start: float
    t_end: float
    n: int
    chunk: ChunkMeta | None = None
    block: SampleBlock | None = None


def _runs(chunks: Sequence[ChunkMeta], parts: dict[int, SampleBlock]) -> list[list[_Item]]:
    """The runs (seq order) that hold a part of the batch: a part and the small chunks (fewer
    than CHUNK_MAX samples) and other parts continuing it without a gap (next seq, at most
    MERGE_MAX_GAP_S apart). ``parts[g]`` lies between ``chunks[g - 1]`` and ``chunks[g]``."""
    items: list[_Item] = []
    for g in range(len(chunks) + 1):
        p = parts.get(g)
        if p is not None:
            t = p.t
            items.append(
                _Item(int(p.seq[0]), int(p.seq[-1]), float(t.min()), float(t.max()), p.n, None, p)
            )
        if g < len(chunks):
            c = chunks[g]
            items.append(_Item(c.seq_start, c.seq_end, c.t_start, c.t_end, c.n, c, None))
    runs: list[list[_Item]] = []
    run: list[_Item] = []
    for it in items:
        joinable = it.block is not None or it.n < CHUNK_MAX
        prev = run[-1] if run else None
        if (
            prev is not None
            and joinable
            and it.seq_start == prev.seq_end + 1
            and it.t_start - prev.t_end <= MERGE_MAX_GAP_S
        ):
            run.append(it)
            continue
        if any(x.block is not None for x in run):
            runs.append(run)
        run = [it] if joinable else []
    if any(x.block is not None for x in run):
        runs.append(run)
    return runs


def store_batch(
    db: Any,
    session_id: uuid.UUID,
    samples: SampleBlock,
    *,
    clinic_id: uuid.UUID,
    robot_id: uuid.UUID | None = None,
    through: bool = True,
) -> IngestResult:
    """Store ``samples`` of a session of ``clinic_id`` idempotently (see module doc).

    Raises :class:`backend.telemetry.codec.CodecError` (a ValueError naming the channel) for
    invalid samples, NotFoundError for another clinic's session (or, with ``robot_id``, a
    session not bound to that robot) and ConflictError if the session has not started; all
    before anything is written. ``through=False`` skips the gap-free prefix (the link keeps
    its own per-link coverage): ``through_seq`` and ``max_seq`` are then None."""
    repo = ChunkRepository(db, clinic_id)
    session = repo.lock_session(session_id)
    if session is None or (robot_id is not None and session.robot_id != robot_id):
        what = "is not a session of this robot" if robot_id is not None else "not found"
        raise NotFoundError(f"session {session_id} {what}")
    if session.status == SessionStatus.PLANNED.value:
        raise ConflictError("the session has not started; start it before sending telemetry")
    block = _normalise(samples)
    block.validate()
    received = block.n
    if received == 0:
        return IngestResult(0, 0, 0, 0, 0, *(repo.through(session_id) if through else _NONE))
    block = _present(block)
    seq = block.seq
    chunks = repo.near(session_id, int(seq[0]), int(seq[-1]), CHUNK_MAX)
    covered = np.zeros(received, dtype=bool)
    for c in chunks:
        lo = np.searchsorted(seq, c.seq_start, side="left")
        hi = np.searchsorted(seq, c.seq_end, side="right")
        covered[lo:hi] = True
    fresh = block if not covered.any() else block.select(~covered)
    rows: list[dict[str, Any]] = []
    gone: list[ChunkMeta] = []
    if fresh.n:
        starts = np.array([c.seq_start for c in chunks], dtype=np.int64)
        group = np.searchsorted(starts, fresh.seq, side="right")  # index of the next chunk
        if group[0] == group[-1]:
            parts = {int(group[0]): fresh}
        else:
            parts = {int(g): fresh.select(group == g) for g in np.unique(group)}
        for run in _runs(chunks, parts):
            if sum(it.n for it in run) < CHUNK_MAX:  # small chunks: encode this batch only
                rows += [_row(it.block, summary=False) for it in run if it.block is not None]
                continue
            # the run reached CHUNK_MAX: compact it into full chunks (one decode per sample)
            old = [it.chunk for it in run if it.chunk is not None]
            need = [c.id for c in old if recent_small.get_chunk(c.id, ("seq",)) is None]
            blobs = repo.columns_of(session_id, need, "blob") if need else {}
            blocks = [_block_of(it, blobs) for it in run]
            for c in old:  # compacted: gone once this commits
                recent_small.discard(c.id)
                decoded_columns.discard(c.id)
            whole = SampleBlock.concat(_aligned(blocks)) if len(blocks) > 1 else blocks[0]
            for k in range(0, whole.n, CHUNK_MAX):
                piece = _slice(whole, k, k + CHUNK_MAX)
                rows.append(_row(piece, summary=piece.n >= CHUNK_MAX))
            gone += old
    stored = fresh.n
    # everything is encoded: now write (delete the compacted chunks first: seq_start is unique)
    repo.delete_ids(session_id, [c.id for c in gone])
    repo.insert(session_id, rows)
    if stored:
        stale = None
        if SessionStatus(session.status) in TERMINAL and session.summary is not None:
            stale = {**session.summary, "stale": True}
        repo.count_samples(session_id, stored, stale)
    return IngestResult(
        received,
        stored,
        received - stored,
        len(rows),
        len(gone),
        *(repo.through(session_id) if through else _NONE),
    )


_NONE: tuple[None, None] = (None, None)


def load_block(
    db: Any,
    clinic_id: uuid.UUID,
    session_id: uuid.UUID,
    channels: Sequence[str] | None = None,
    t_from: float | None = None,
    t_to: float | None = None,
) -> SampleBlock:
    """Decoded samples of a session (optionally only ``channels`` and a time window), sorted by
    seq. A channel missing from some chunks is NaN there; one missing everywhere is absent."""
    rows = ChunkRepository(db, clinic_id).in_window(session_id, t_from, t_to)
    blocks = [decode_chunk(r[4], channels) for r in rows]
    if not blocks:
        return SampleBlock(np.empty(0, np.int64), np.empty(0), {})
    names = sorted({k for b in blocks for k in b.values}, key=lambda k: CHANNEL_BY_NAME[k].id)
    for b in blocks:
        for k in names:
            if k not in b.values:
                b.values[k] = np.full(b.n, np.nan)
    out = SampleBlock.concat(blocks)
    order = np.argsort(out.seq, kind="stable")
    if not bool(np.all(np.diff(order) == 1)):
        out = SampleBlock(
            out.seq[order], out.t[order], {k: v[order] for k, v in out.values.items()}
        )
    if t_from is not None or t_to is not None:
        keep = np.ones(out.n, dtype=bool)
        if t_from is not None:
            keep &= out.t >= t_from
        if t_to is not None:
            keep &= out.t <= t_to
        out = out.select(keep)
    return out


@dataclass(frozen=True, slots=True)
class ChannelSeries:
    """One channel in a window: ``t`` (s) and ``v`` (SI ``unit``), at most ``max_points``;
    ``min`` / ``max`` over every sample of the window (not only the kept points)."""

    name: str
    unit: str
    t: list[float]
    v: list[float]
    min: float | None
    max: float | None
    downsampled: bool


@dataclass(frozen=True, slots=True)
class Window:
    t_from: float | None
    t_to: float | None
    samples: int
    max_points: int
    channels: list[ChannelSeries]


def _series(name: str, t: np.ndarray, v: np.ndarray, idx: np.ndarray | None) -> ChannelSeries:
    finite = v[np.isfinite(v)]
    tt, vv = (t, v) if idx is None else (t[idx], v[idx])
    return ChannelSeries(
        name=name,
        unit=CHANNEL_BY_NAME[name].unit,
        t=np.round(tt, 6).tolist(),
        v=np.asarray(vv, dtype=np.float64).tolist(),
        min=float(finite.min()) if finite.size else None,
        max=float(finite.max()) if finite.size else None,
        downsampled=idx is not None,
    )


def query_window(
    db: Any,
    clinic_id: uuid.UUID,
    session_id: uuid.UUID,
    *,
    channels: Sequence[str],
    t_from: float | None = None,
    t_to: float | None = None,
    max_points: int = 1000,
) -> Window:
    """Samples of ``channels`` in ``[t_from, t_to]`` s, each downsampled by LTTB to at most
    ``max_points`` points (first and last kept; NaN samples skipped).

    A window of more than ``SUMMARY_FROM * max_points`` samples (``BUCKET / 2 * max_points``:
    the buckets' extremes are at least ``max_points`` points) is read from the chunks' stored
    summaries (:mod:`backend.telemetry.summary`: every bucket's min and max with their times)
    instead of the full-rate data, then reduced by LTTB: only the chunks at the window's ends
    (and the small chunks of a running session's tail, which have no summary yet) are
    decoded. ``min``/``max`` stay exact, and every local extreme of a bucket reaches LTTB.
    A shorter window takes the full chunks' decoded columns from the process's bounded cache
    (:mod:`backend.telemetry.chunk_cache`) and decodes only the others."""
    meta = ChunkRepository(db, clinic_id).window_meta(session_id, t_from, t_to)
    if sum(int(m[3]) for m in meta) > SUMMARY_FROM * max_points:
        w = _query_summaries(db, clinic_id, session_id, meta, channels, t_from, t_to,
                             max_points)  # fmt: skip
        if w is not None:
            return w
        meta = ChunkRepository(db, clinic_id).window_meta(session_id, t_from, t_to)
        w = _query_summaries(db, clinic_id, session_id, meta, channels, t_from, t_to,
                             max_points)  # fmt: skip
        if w is not None:  # else: compacted again under us; the full-rate path below
            return w
    got = _window_columns(db, clinic_id, session_id, meta, channels, t_from, t_to)
    if got is None:  # a chunk was compacted between the two statements: read them again
        block = load_block(db, clinic_id, session_id, channels, t_from, t_to)
        got = block.t, block.values
    t, values = got
    out: list[ChannelSeries] = []
    for name in channels:
        if name not in values:
            continue
        v = values[name]
        ok = np.isfinite(v)
        tt, vv = (t, v) if bool(ok.all()) else (t[ok], v[ok])
        idx = lttb_indices(tt, vv, max_points) if tt.shape[0] > max_points else None
        out.append(_series(name, tt, vv, idx))
    return Window(t_from, t_to, int(t.shape[0]), max_points, out)


def _names(channels: Sequence[str]) -> tuple[str, ...]:
    """The known data channels of ``channels``, once each, in the order given."""
    return tuple(dict.fromkeys(c for c in channels if c in CHANNEL_BY_NAME and c != "t"))


def _chunk_columns(
    db: Any,
    clinic_id: uuid.UUID,
    session_id: uuid.UUID,
    meta: Sequence[_Meta],
    names: tuple[str, ...],
) -> list[list[Column]] | None:
    """Per chunk of ``meta``: [t, *names] decoded (None: a channel the chunk lacks), from
    :data:`decoded_columns` when cached (put there when decoded: chunks never change), only
    the other chunks' blobs read. None if a listed chunk is gone (compacted since ``meta`` was
    read)."""
    cols = ("t", *names)
    found: list[list[Column] | None] = [decoded_columns.get_chunk(m[0], cols) for m in meta]
    need = [m[0] for m, f in zip(meta, found, strict=True) if f is None]
    blobs = ChunkRepository(db, clinic_id).columns_of(session_id, need, "blob") if need else {}
    out: list[list[Column]] = []
    for m, f in zip(meta, found, strict=True):
        if f is None:
            blob = blobs.get(m[0])
            if blob is None:
                return None
            block = decode_chunk(blob, names)
            f = [block.t, *(block.values.get(k) for k in names)]
            decoded_columns.put_chunk(m[0], dict(zip(cols, f, strict=True)))
        out.append(f)
    return out


def _stored_summaries(
    db: Any,
    clinic_id: uuid.UUID,
    session_id: uuid.UUID,
    meta: Sequence[_Meta],
    names: list[str],
) -> list[ChunkSummary] | None:
    """The stored summaries (``names`` only) of full chunks ``meta``: decoded per channel into
    :data:`decoded_columns` (keys ``"summary:" + name``; a few hundred bytes each), so only
    the summaries not cached are read. None if one of them is gone."""
    keys = tuple(_SUMMARY_KEY + k for k in names)
    cached = [decoded_columns.get_chunk(m[0], keys) for m in meta]
    missing = [m[0] for m, c in zip(meta, cached, strict=True) if c is None]
    repo = ChunkRepository(db, clinic_id)
    blobs = repo.columns_of(session_id, missing, "summary") if missing else {}
    if any(blobs.get(i) is None for i in missing):
        return None
    fresh = iter(decode_summaries([blobs[i] for i in missing], names))  # type: ignore[misc]
    out: list[ChunkSummary] = []
    for m, c in zip(meta, cached, strict=True):
        if c is None:
            summary = next(fresh)
            cols: dict[str, Column] = {
                _SUMMARY_KEY + k: (
                    np.array(summary.channel(k), dtype=np.int64) if k in summary.names else None
                )
                for k in names
            }
            decoded_columns.put_chunk(m[0], cols)
            out.append(summary)
            continue
        present = [(k, r) for k, r in zip(names, c, strict=True) if r is not None]
        rows = (
            np.concatenate([r for _, r in present]) if present else np.empty((0, 0), dtype=np.int64)
        )
        out.append(ChunkSummary(tuple(k for k, _ in present), rows))
    return out


_SUMMARY_KEY = "summary:"


def _window_columns(
    db: Any,
    clinic_id: uuid.UUID,
    session_id: uuid.UUID,
    meta: Sequence[_Meta],
    channels: Sequence[str],
    t_from: float | None,
    t_to: float | None,
) -> tuple[FloatArray, dict[str, FloatArray]] | None:
    """``t`` and the ``channels`` of the chunks ``meta`` (by seq, as :func:`load_block`) in
    ``[t_from, t_to]``: the full chunks' columns from :data:`decoded_columns` when cached (and
    put there when decoded), only the others' blobs read and decoded. None if a listed chunk
    is gone (compacted by an ingest since ``meta`` was read)."""
    names = _names(channels)
    got = _chunk_columns(db, clinic_id, session_id, meta, names)
    if got is None:
        return None
    ts: list[FloatArray] = []
    per: dict[str, list[FloatArray | None]] = {k: [] for k in names}
    for f in got:
        t_chunk = f[0]
        assert t_chunk is not None
        ts.append(t_chunk)
        for k, col in zip(names, f[1:], strict=True):
            per[k].append(col)
    if not ts:
        return np.empty(0), {}
    # always a new array: the cached columns are read-only, and a read-only array would make
    # numba compile the LTTB kernel again for that type (seconds) in the request
    t = np.concatenate(ts)
    values: dict[str, FloatArray] = {}
    for k in names:
        parts = per[k]
        if all(c is None for c in parts):
            continue  # not stored in any chunk of the window: absent
        filled = [
            np.full(tc.shape[0], np.nan) if c is None else c
            for c, tc in zip(parts, ts, strict=True)
        ]
        values[k] = np.concatenate(filled)
    if t_from is not None or t_to is not None:
        keep = np.ones(t.shape[0], dtype=bool)
        if t_from is not None:
            keep &= t >= t_from
        if t_to is not None:
            keep &= t <= t_to
        if not bool(keep.all()):
            t = t[keep]
            values = {k: v[keep] for k, v in values.items()}
    return t, values


def _in_window(block: SampleBlock, t_from: float | None, t_to: float | None) -> SampleBlock:
    keep = np.ones(block.n, dtype=bool)
    if t_from is not None:
        keep &= block.t >= t_from
    if t_to is not None:
        keep &= block.t <= t_to
    return block if bool(keep.all()) else block.select(keep)


_Point = tuple[float, float] | None


def _ends(block: SampleBlock, name: str) -> tuple[_Point, _Point]:
    """(t, v) of the first and of the last measured sample of a channel in a block."""
    v = block.values.get(name)
    if v is None:
        return None, None
    ok = np.flatnonzero(np.isfinite(v))
    if ok.size == 0:
        return None, None
    i, j = int(ok[0]), int(ok[-1])
    return (float(block.t[i]), float(v[i])), (float(block.t[j]), float(v[j]))


def _query_summaries(
    db: Any,
    clinic_id: uuid.UUID,
    session_id: uuid.UUID,
    meta: Sequence[_Meta],
    channels: Sequence[str],
    t_from: float | None,
    t_to: float | None,
    max_points: int,
) -> Window | None:
    """:func:`query_window` from the chunks' summaries (see there); None if a chunk is gone
    (compacted since ``meta`` was read). Consecutive decoded chunks (a running session's tail
    of small chunks) are summarised together."""
    names = list(_names(channels))
    ids = [m[0] for m in meta]
    partial = {
        m[0]
        for m in meta
        if (t_from is not None and m[1] < t_from) or (t_to is not None and m[2] > t_to)
    }
    partial |= {ids[0], ids[-1]}  # the window's first and last samples are kept exactly
    dec_meta = [m for m in meta if m[0] in partial or not m[4]]
    columns = _chunk_columns(db, clinic_id, session_id, dec_meta, tuple(names))
    if columns is None:
        return None
    decoded = {m[0]: f for m, f in zip(dec_meta, columns, strict=True)}
    stored = _stored_summaries(
        db, clinic_id, session_id, [m for m in meta if m[0] not in decoded], names
    )
    if stored is None:
        return None
    parts: list[ChunkSummary] = []
    ends: list[SampleBlock | None] = []  # the decoded block of a part (None: stored summary)
    samples = 0
    k = 0
    run: list[SampleBlock] = []  # consecutive decoded chunks, summarised together

    def flush() -> None:
        if run:
            block = SampleBlock.concat(_aligned(run)) if len(run) > 1 else run[0]
            parts.append(summarise_block(block).select(names))
            ends.append(block)
            run.clear()

    for m in meta:
        f = decoded.get(m[0])
        if f is None:
            flush()
            parts.append(stored[k])
            k += 1
            ends.append(None)
            samples += int(m[3])
            continue
        t_chunk = f[0]
        assert t_chunk is not None
        values = {c: v for c, v in zip(names, f[1:], strict=True) if v is not None}
        block = _in_window(
            SampleBlock(np.zeros(t_chunk.shape[0], np.int64), t_chunk, values), t_from, t_to
        )
        if block.n == 0:
            continue
        samples += block.n
        run.append(block)
    flush()
    first: dict[str, _Point] = {}
    last: dict[str, _Point] = {}
    if ends and ends[0] is not None and ends[-1] is not None:
        for name in names:
            first[name] = _ends(ends[0], name)[0]
            last[name] = _ends(ends[-1], name)[1]
    out: list[ChannelSeries] = []
    for name in names:
        got = points(name, parts)
        if got is None:
            continue
        tt, vv, lo, hi = got
        a, b = first.get(name), last.get(name)
        if a is not None and b is not None:
            tt = np.concatenate(([a[0]], tt, [b[0]]))
            vv = np.concatenate(([a[1]], vv, [b[1]]))
            dup = np.concatenate(([False], np.diff(tt) == 0))  # an end sample was an extreme
            if bool(dup.any()):
                tt, vv = tt[~dup], vv[~dup]
        if tt.shape[0] > max_points:
            idx = lttb_indices(tt, vv, max_points)
            tt, vv = tt[idx], vv[idx]
        out.append(
            ChannelSeries(
                name=name,
                unit=CHANNEL_BY_NAME[name].unit,
                t=np.round(tt, 6).tolist(),
                v=vv.tolist(),
                min=lo,
                max=hi,
                downsampled=True,
            )
        )
    return Window(t_from, t_to, samples, max_points, out)


def warm_up() -> None:
    """Compile (or load from numba's cache) the encode, decode and LTTB kernels, so that the
    first telemetry batch or query of a server does not pay for it."""
    n = 16
    block = SampleBlock(np.arange(n), np.arange(n) / 500.0, {"q_shoulder": np.zeros(n)})
    decode_chunk(encode_chunk(block))
    decode_chunk(encode_chunk(block, one_frame=True))
    decode_summary(encode_summary(block))
    lttb_indices(block.t, block.values["q_shoulder"], 4)


def summarise_session(
    db: Any, clinic_id: uuid.UUID, session_id: uuid.UUID
) -> dict[str, Any] | None:
    """:func:`backend.telemetry.metrics.session_summary` of the stored telemetry (None if
    there is none); only the channels it reads are decoded."""
    block = load_block(db, clinic_id, session_id, SUMMARY_CHANNELS)
    if block.n == 0:
        return None
    return session_summary(block)


def session_is(db: Any, clinic_id: uuid.UUID, session_id: uuid.UUID) -> TherapySession:
    """The session (404 for other clinics')."""
    return SessionRepository(db, clinic_id).get_or_404(session_id)
