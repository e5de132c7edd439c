"""Per-chunk plotting summary: min and max of every channel per bucket of samples, written at
ingest next to the full-rate chunk once the chunk is full (``CHUNK_MAX`` samples), so a
long-window plot decodes full-rate data only for the chunks at its ends.

A chunk of ``n`` samples is cut into ``ceil(n / bucket)`` buckets of :data:`BUCKET` samples
(the last one may be shorter). For every stored data channel and bucket the summary keeps the
smallest and the largest value together with the time of the sample that holds it, and how
many samples of the bucket are measured (not NaN). Values and times are the channel's (and
``t``'s) quantised integers, so a summary reproduces exactly what decoding the chunk would give
for those samples.

Blob layout, little endian (summary version 1)::

    header   "<4sBBBHIH"  magic b"PNTS", version, flags (bit 0: zstd), width (bytes per
             integer: 1, 2, 4 or 8), bucket, buckets, channels
    ids      one byte per channel (channel ids, ascending)
    payload  int64 matrix of shape (5 * channels, buckets), rows per channel: t_min, v_min,
             t_max, v_max, finite count; first difference along the buckets (the first column
             verbatim), zig-zag, narrowed to ``width`` bytes, byte-shuffled, compressed in one frame
             (zstd level 3 like the chunks; raw DEFLATE without the zstandard package)

A query over a window longer than ``BUCKET * max_points`` samples (see
:func:`backend.telemetry.service.query_window`) turns each bucket into its two extreme points
(in time order; one point when both are the same sample): the M4 idea of Jugel et al. (VLDB
2014) without the first/last points, which LTTB then reduces to ``max_points``. Every local
extreme of a bucket survives into LTTB's input, so spikes are not lost; the window's min and max
stay exact.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from backend.telemetry.channels import CHANNEL_BY_ID, CHANNEL_BY_NAME
from backend.telemetry.codec import CodecError, SampleBlock, _zc, _zd

__all__ = [
    "BUCKET",
    "SUMMARY_VERSION",
    "ChunkSummary",
    "decode_summary",
    "encode_summary",
    "summarise",
]

SUMMARY_VERSION = 1
BUCKET = 128  # samples per bucket (0.256 s at 500 Hz): 16 buckets per full chunk
_MAGIC = b"PNTS"
_HEADER = struct.Struct("<4sBBBHIH")
_ZSTD = 1
_ROWS = 5  # t_min, v_min, t_max, v_max, finite count
_I64_MAX = np.iinfo(np.int64).max
_I64_MIN = np.iinfo(np.int64).min

try:
    import zstandard as _zstd
except ImportError:  # pragma: no cover - a declared dependency
    _zstd = None  # type: ignore[assignment]

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]


@dataclass(slots=True)
class ChunkSummary:
    """Per-bucket extremes of some channels as stored: ``names`` (channel names) and ``rows``,
    the int64 matrix of shape (5 * channels, buckets): per channel t_min, v_min, t_max, v_max
    (quantised integers of ``t`` and of the channel) and the measured-sample count (0: the
    bucket holds no value, its other entries are meaningless). :func:`points` gives SI."""

    names: tuple[str, ...]
    rows: IntArray

    def select(self, names: Sequence[str]) -> ChunkSummary:
        """The rows of ``names`` that are present (in the order given)."""
        idx = [self.names.index(n) for n in names if n in self.names]
        if idx == list(range(len(self.names))):
            return self
        take = [_ROWS * i + r for i in idx for r in range(_ROWS)]
        return ChunkSummary(tuple(self.names[i] for i in idx), self.rows[take])

    def channel(self, name: str) -> IntArray:
        """The (5, buckets) integer rows of one channel."""
        i = self.names.index(name)
        return self.rows[_ROWS * i : _ROWS * i + _ROWS]


BoolArray = npt.NDArray[np.bool_]


def _matrix(block: SampleBlock, bucket: int) -> tuple[list[int], IntArray]:
    """Channel ids and the (5 * channels, buckets) integer matrix of a block (vectorised over
    the channels: one (channels, buckets, bucket) array)."""
    n = block.n
    nb = -(-n // bucket)
    pad = nb * bucket - n
    names = [
        k
        for k in sorted(block.values, key=lambda k: CHANNEL_BY_NAME[k].id)
        if not bool(np.all(np.isnan(block.values[k])))  # not measured: not stored
    ]
    ids = [CHANNEL_BY_NAME[k].id for k in names]
    t_int = np.rint(block.t / CHANNEL_BY_NAME["t"].quantum).astype(np.int64)
    t_pad = np.concatenate((t_int, np.zeros(pad, np.int64))).reshape(nb, bucket)
    if not names:
        return ids, np.empty((0, nb), dtype=np.int64)
    vals = np.stack([block.values[k] for k in names])
    quanta = np.array([CHANNEL_BY_NAME[k].quantum for k in names])[:, None]
    ok = ~np.isnan(vals)
    ints = np.rint(np.where(ok, vals, 0.0) / quanta).astype(np.int64)
    if pad:
        ints = np.pad(ints, ((0, 0), (0, pad)))
        ok = np.pad(ok, ((0, 0), (0, pad)))
    k = len(names)
    ints = ints.reshape(k, nb, bucket)
    ok = ok.reshape(k, nb, bucket)
    lo = np.argmin(np.where(ok, ints, _I64_MAX), axis=2)[..., None]
    hi = np.argmax(np.where(ok, ints, _I64_MIN), axis=2)[..., None]
    tt = np.broadcast_to(t_pad, ints.shape)
    cnt = ok.sum(axis=2)
    has = cnt > 0
    out = np.stack(
        (
            np.take_along_axis(tt, lo, axis=2)[..., 0],
            np.take_along_axis(ints, lo, axis=2)[..., 0],
            np.take_along_axis(tt, hi, axis=2)[..., 0],
            np.take_along_axis(ints, hi, axis=2)[..., 0],
            cnt,
        ),
        axis=1,
    )  # (channels, 5, buckets)
    out[:, :4] *= has[:, None, :]
    return ids, out.reshape(_ROWS * k, nb).astype(np.int64)


def _to_summary(ids: list[int], rows: IntArray) -> ChunkSummary:
    return ChunkSummary(tuple(CHANNEL_BY_ID[i].name for i in ids), rows)


def summarise(block: SampleBlock, bucket: int = BUCKET) -> ChunkSummary:
    """The summary of a (decoded) block without encoding it: what :func:`decode_summary` of
    :func:`encode_summary` gives."""
    if block.n == 0:
        raise CodecError("seq", "a summary needs at least one sample")
    ids, rows = _matrix(block, bucket)
    return _to_summary(ids, rows)


def encode_summary(block: SampleBlock, bucket: int = BUCKET) -> bytes:
    """The summary blob of a chunk's samples (see the module docstring)."""
    if block.n == 0:
        raise CodecError("seq", "a summary needs at least one sample")
    if not 1 <= bucket <= 65535:
        raise CodecError("bucket", f"must be in [1, 65535], got {bucket}")
    ids, rows = _matrix(block, bucket)
    nb = rows.shape[1]
    d = rows.copy()
    if nb > 1:
        d[:, 1:] = np.diff(rows, axis=1)
    z = ((d << 1) ^ (d >> 63)).astype("<u8")
    top = int(z.max()) if z.size else 0
    width = 1 if top < 2**8 else 2 if top < 2**16 else 4 if top < 2**32 else 8
    raw = z.astype(f"<u{width}").view(np.uint8).reshape(-1, width).T.tobytes()
    if _zstd is not None:
        flags, payload = _ZSTD, _zc().compress(raw)
    else:  # pragma: no cover
        c = zlib.compressobj(6, zlib.DEFLATED, -15)
        flags, payload = 0, c.compress(raw) + c.flush()
    head = _HEADER.pack(_MAGIC, SUMMARY_VERSION, flags, width, bucket, nb, len(ids))
    return head + bytes(ids) + payload


def _parse(blob: bytes) -> tuple[int, int, int, list[int], bytes]:
    """(width, buckets, channel count, channel ids, raw shuffled payload) of a summary blob."""
    try:
        magic, version, flags, width, _bucket, nb, count = _HEADER.unpack_from(blob, 0)
    except struct.error as exc:
        raise CodecError("summary", "truncated header") from exc
    if magic != _MAGIC or version != SUMMARY_VERSION or width not in (1, 2, 4, 8):
        raise CodecError("summary", f"not a version {SUMMARY_VERSION} telemetry summary")
    start = _HEADER.size + count
    ids = list(blob[_HEADER.size : start])
    if len(ids) != count or any(i not in CHANNEL_BY_ID for i in ids):
        raise CodecError("summary", "bad channel list")
    expected = width * _ROWS * count * nb
    try:
        if flags & _ZSTD:
            if _zstd is None:  # pragma: no cover
                raise CodecError("summary", "zstd summary but the zstandard package is missing")
            raw = _zd().decompress(blob[start:], max_output_size=expected)
        else:
            raw = zlib.decompress(blob[start:], -15)
    except CodecError:
        raise
    except Exception as exc:  # zlib.error, zstandard.ZstdError
        raise CodecError("summary", f"corrupt payload: {exc}") from None
    if len(raw) != expected:
        raise CodecError("summary", f"payload has {len(raw)} bytes, expected {expected}")
    return width, nb, count, ids, raw


def _rows(z: npt.NDArray[np.unsignedinteger[Any]]) -> IntArray:
    """Undo zig-zag and the first difference along the last axis."""
    z = z.astype(np.uint64)
    d = (z >> np.uint64(1)).astype(np.int64) ^ -(z & np.uint64(1)).astype(np.int64)
    return np.cumsum(d, axis=-1)


def _keep(ids: list[int], channels: Sequence[str] | None) -> tuple[list[int], list[int] | None]:
    """(kept ids, matrix rows to take; None = all)."""
    if channels is None:
        return ids, None
    keep = [k for k, i in enumerate(ids) if CHANNEL_BY_ID[i].name in channels]
    if len(keep) == len(ids):
        return ids, None
    return [ids[k] for k in keep], [_ROWS * k + r for k in keep for r in range(_ROWS)]


def decode_summary(blob: bytes, channels: Sequence[str] | None = None) -> ChunkSummary:
    """Decode a summary blob (optionally only ``channels``; absent ones are left out)."""
    width, nb, count, ids, raw = _parse(blob)
    planes = np.frombuffer(raw, np.uint8).reshape(width, -1)
    z = np.ascontiguousarray(planes.T).view(f"<u{width}").reshape(_ROWS * count, nb)
    ids, take = _keep(ids, channels)
    return _to_summary(ids, _rows(z if take is None else z[take]))


def decode_summaries(
    blobs: Sequence[bytes], channels: Sequence[str] | None = None
) -> list[ChunkSummary]:
    """:func:`decode_summary` of many blobs (in order); the blobs with the same layout (bucket
    count and channels, the rule for a session's full chunks) are undone in one numpy pass."""
    parsed = [_parse(b) for b in blobs]
    out: list[ChunkSummary | None] = [None] * len(parsed)
    groups: dict[tuple[int, int, tuple[int, ...]], list[int]] = {}
    for k, (width, nb, _count, ids, _raw) in enumerate(parsed):
        groups.setdefault((width, nb, tuple(ids)), []).append(k)
    for (width, nb, ids_t), members in groups.items():
        count = len(ids_t)
        raw = b"".join(parsed[k][4] for k in members)
        m = len(members)
        planes = np.frombuffer(raw, np.uint8).reshape(m, width, _ROWS * count * nb)
        z = np.ascontiguousarray(planes.transpose(0, 2, 1)).view(f"<u{width}")
        z = z.reshape(m, _ROWS * count, nb)
        ids, take = _keep(list(ids_t), channels)
        rows = _rows(z if take is None else z[:, take])
        for j, k in enumerate(members):
            out[k] = _to_summary(ids, rows[j])
    return [s for s in out if s is not None]


def points(
    name: str, parts: Sequence[ChunkSummary]
) -> tuple[FloatArray, FloatArray, float, float] | None:
    """The extreme points of channel ``name`` over ``parts`` (chunk summaries in time order),
    SI: (t, v, min, max) with, per bucket holding a value, (t_min, v_min) and (t_max, v_max)
    ordered by time (once when they are the same sample); None when no part has a value."""
    blocks = [p.channel(name) for p in parts if name in p.names]
    if not blocks:
        return None
    r = blocks[0] if len(blocks) == 1 else np.concatenate(blocks, axis=1)
    cnt = r[4] > 0
    if not bool(cnt.any()):
        return None
    r = r[:, cnt]
    t1, v1, t2, v2 = r[0], r[1], r[2], r[3]
    first = t1 <= t2
    ta, tb = np.where(first, t1, t2), np.where(first, t2, t1)
    va, vb = np.where(first, v1, v2), np.where(first, v2, v1)
    t = np.stack((ta, tb), axis=1)
    v = np.stack((va, vb), axis=1)
    keep = np.stack((np.ones(ta.shape[0], bool), ta != tb), axis=1)
    t_q = CHANNEL_BY_NAME["t"].quantum
    q = CHANNEL_BY_NAME[name].quantum
    return (
        t[keep].astype(np.float64) * t_q,
        v[keep].astype(np.float64) * q,
        float(v1.min()) * q,
        float(v2.max()) * q,
    )
