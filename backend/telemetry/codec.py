"""Compact, chunked telemetry codec (numpy + zstd, or zlib; no database).

A chunk holds ``n`` consecutive samples (control ticks) of a set of channels
(:mod:`backend.telemetry.channels`). Each channel is stored independently, so a query decodes
only the channels it needs:

1. quantise: ``k = rint(value / quantum)`` (int64; the quantum is the channel's resolution);
2. delta-encode of order 0, 1 or 2 (the one with the smallest entropy estimate; the first
   ``order`` integers are kept verbatim in the directory);
3. zig-zag map to unsigned, narrow to the smallest width (1, 2, 4 or 8 bytes) that holds it,
   byte-shuffle (all low bytes, then all next bytes, ...);
4. compress: zstd level 3 (header flag bit 0 set), or raw DEFLATE (zlib, no wrapper) when the
   ``zstandard`` package is missing; the decoder reads both. Each channel's payload is a frame
   of its own, except in a *one-frame* blob (header flag bit 1, ``encode_chunk(one_frame=True)``,
   what ingest writes for the small chunks it compacts soon): there all payloads and masks are
   concatenated uncompressed and compressed as ONE frame (one compressor call per chunk, and
   cross-channel context), and a decoder inflates that frame before reading any channel.

Steps 2-3 run in one compiled pass per channel (numba, :func:`_encode_loop`; the order's cost
is estimated on at most :data:`_COST_SAMPLES` evenly spaced samples, 64 in a one-frame blob),
with a numpy fallback.

NaN means "not measured": a channel that is NaN throughout is not stored at all; otherwise the
NaN positions are kept as a deflated bit mask (values there are carried forward before the
delta step, so they cost almost nothing). Infinities are refused.

Blob layout, little endian (codec versions 1 and 2)::

    header     "<4sBBIH"  magic b"PNTM", version, flags (bit 0: zstd, bit 1: one frame), n,
               channel count
    directory  per channel, fixed 36 bytes "<BBBBdqqII": id, order, width, flags, quantum,
               first integer, first difference (the ``order`` initial values; 0 if unused),
               payload length, NaN-mask length (0 without NaN)
    payloads   concatenated in directory order (each channel's payload, then its NaN mask);
               in a one-frame blob the lengths are uncompressed and the rest of the blob is
               the single compressed frame of that concatenation

The fixed-size directory is read in one vectorised step, so a query touching few of the
channels of many chunks pays almost nothing for the others.

Versions (the header byte; :func:`decode_chunk` reads both, anything else is refused):

- 1: a compressed frame per channel (flag bit 1 clear). Per-channel blobs are still written as
  version 1, in exactly the layout of the codec before one-frame blobs (d5b6df1), so that code
  reads them (after a rollback the full, compacted chunks stay readable).
- 2 (:data:`CODEC_VERSION`): a one-frame blob (flag bit 1 set). A decoder that knows version 1
  only ignores flag bit 1 and would take the single frame for per-channel frames ("corrupt
  payload" / "truncated payload"); version 2 makes it refuse the blob cleanly ("not a version
  1 telemetry chunk"). The codec of 58e2cc3 .. 049174e wrote one-frame blobs as version 1 with
  flag bit 1 set; those are still read (as one-frame blobs).

Header flag bits other than 0 and 1 are refused (a later codec must bump the version anyway).

Decoding reproduces every value to within half its quantum (exactly for integer channels).
"""

from __future__ import annotations

import math
import struct
import threading
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from backend.telemetry.channels import CHANNEL_BY_ID, CHANNEL_BY_NAME

__all__ = [
    "CODEC_VERSION",
    "CodecError",
    "SampleBlock",
    "blob_version",
    "decode_chunk",
    "encode_chunk",
]

CODEC_VERSION = 2  # the newest blob version written (one-frame blobs); per-channel ones are 1
_VERSION_PER_CHANNEL = 1  # the first codec's layout, still read by code from before version 2
_VERSIONS = (1, 2)  # read by decode_chunk
_MAGIC = b"PNTM"
_HEADER = struct.Struct("<4sBBIH")
_ENTRY = struct.Struct("<BBBBdqqII")
_ENTRY_DTYPE = np.dtype(
    [("id", "u1"), ("order", "u1"), ("width", "u1"), ("flags", "u1"), ("quantum", "<f8"),
     ("i0", "<i8"), ("i1", "<i8"), ("length", "<u4"), ("mask", "<u4")]
)  # fmt: skip
_HAS_NAN = 1
_LIMIT = 2**61  # quantised magnitudes above this could overflow second differences
_LEVEL = 6  # zlib
_ZSTD_LEVEL = 3
_ZSTD = 1  # header flag: payloads are zstd frames
_FRAME = 2  # header flag: all payloads in one frame (the directory's lengths are uncompressed)

try:
    import zstandard as _zstd
except ImportError:  # pragma: no cover - a declared dependency
    _zstd = None  # type: ignore[assignment]

_local = threading.local()  # zstd (de)compressor objects are not thread-safe


def _zc() -> Any:
    c = getattr(_local, "zc", None)
    if c is None:
        c = _local.zc = _zstd.ZstdCompressor(level=_ZSTD_LEVEL)
    return c


def _zd() -> Any:
    d = getattr(_local, "zd", None)
    if d is None:
        d = _local.zd = _zstd.ZstdDecompressor()
    return d


FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


class CodecError(ValueError):
    """A telemetry block cannot be encoded (non-finite or out-of-range value, unknown channel,
    inconsistent lengths) or a blob cannot be decoded. ``field`` names the offending channel."""

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"telemetry {field}: {message}")


@dataclass(slots=True)
class SampleBlock:
    """Columnar samples, all arrays of shape (n,).

    ``seq`` int64 tick numbers (strictly increasing), ``t`` float64 seconds since the session
    start, ``values`` maps channel names (see ``channels.py``) to float64 arrays in SI units.
    """

    seq: IntArray
    t: FloatArray
    values: dict[str, FloatArray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.seq = np.asarray(self.seq, dtype=np.int64).reshape(-1)
        self.t = np.asarray(self.t, dtype=np.float64).reshape(-1)
        self.values = {
            k: np.asarray(v, dtype=np.float64).reshape(-1) for k, v in self.values.items()
        }

    @property
    def n(self) -> int:
        return int(self.seq.shape[0])

    def validate(self) -> None:
        """Raise :class:`CodecError` unless lengths agree, ``seq`` strictly increases, every
        channel is known and no value is infinite (NaN = not measured is allowed)."""
        n = self.n
        if self.t.shape[0] != n:
            raise CodecError("t", f"has {self.t.shape[0]} values, seq has {n}")
        if n > 1 and not bool(np.all(np.diff(self.seq) > 0)):
            raise CodecError("seq", "must be strictly increasing")
        if not bool(np.all(np.isfinite(self.t))):
            raise CodecError("t", "must be finite")
        for name, arr in self.values.items():
            if name in ("seq", "t") or name not in CHANNEL_BY_NAME:
                raise CodecError(name, "unknown telemetry channel")
            if arr.shape[0] != n:
                raise CodecError(name, f"has {arr.shape[0]} values, seq has {n}")
        if self.values and bool(np.isinf(np.stack(list(self.values.values()))).any()):
            for name, arr in self.values.items():  # one check for all, then name the first
                if bool(np.any(np.isinf(arr))):
                    raise CodecError(name, "must not be infinite")

    def select(self, mask: npt.NDArray[np.bool_]) -> SampleBlock:
        """The samples where ``mask`` (shape (n,)) is true."""
        return SampleBlock(
            self.seq[mask], self.t[mask], {k: v[mask] for k, v in self.values.items()}
        )

    @staticmethod
    def concat(blocks: Iterable[SampleBlock]) -> SampleBlock:
        """Samples of ``blocks`` in the order given; the channel sets must be equal."""
        items = list(blocks)
        if not items:
            return SampleBlock(np.empty(0, np.int64), np.empty(0))
        names = set(items[0].values)
        for b in items[1:]:
            if set(b.values) != names:
                raise CodecError("channels", "blocks to concatenate have different channels")
        return SampleBlock(
            np.concatenate([b.seq for b in items]),
            np.concatenate([b.t for b in items]),
            {k: np.concatenate([b.values[k] for b in items]) for k in names},
        )


def _quantise(name: str, values: FloatArray | IntArray, quantum: float) -> IntArray:
    if values.dtype == np.int64 and quantum == 1.0:
        k = values.astype(np.int64)
    else:
        scaled = np.asarray(values, dtype=np.float64) / quantum
        if not bool(np.all(np.isfinite(scaled))):
            raise CodecError(name, "must be finite")
        if scaled.size and float(np.max(np.abs(scaled))) >= _LIMIT:
            raise CodecError(name, f"magnitude too large for a quantum of {quantum:g}")
        k = np.rint(scaled).astype(np.int64)
    if k.size and int(np.max(np.abs(k))) >= _LIMIT:
        raise CodecError(name, "magnitude too large to store")
    return k


def _pack(ints: IntArray) -> tuple[int, bytes]:
    """Zig-zag, narrow, byte-shuffle and deflate; returns (width, payload)."""
    z = ((ints << 1) ^ (ints >> 63)).astype(np.uint64)
    top = int(z.max()) if z.size else 0
    width = 1 if top < 2**8 else 2 if top < 2**16 else 4 if top < 2**32 else 8
    narrow = z.astype(f"<u{width}")
    return width, _compress(narrow.view(np.uint8).reshape(-1, width).T.tobytes())


def _inflate(payload: bytes | memoryview, expected: int, zstd: bool | None) -> bytes:
    """Decompress ``payload`` (``zstd`` None: stored as is, in a one-frame blob's payloads)."""
    if zstd is None:
        if len(payload) != expected:
            raise CodecError("blob", f"payload has {len(payload)} bytes, expected {expected}")
        return payload  # type: ignore[return-value]
    try:
        if zstd:
            if _zstd is None:  # pragma: no cover
                raise CodecError("blob", "zstd chunk but the zstandard package is missing")
            raw: bytes = _zd().decompress(payload, max_output_size=expected)
        else:
            raw = zlib.decompress(payload, -15)
    except CodecError:
        raise
    except Exception as exc:  # zlib.error, zstandard.ZstdError
        raise CodecError("blob", f"corrupt payload: {exc}") from None
    if len(raw) != expected:
        raise CodecError("blob", f"payload has {len(raw)} bytes, expected {expected}")
    return raw


def _unpack(payload: bytes | memoryview, width: int, m: int, zstd: bool | None) -> IntArray:
    """Inverse of :func:`_pack`: ``m`` signed integers."""
    raw = _inflate(payload, width * m, zstd)
    planes = np.frombuffer(raw, dtype=np.uint8).reshape(width, m)
    z = np.ascontiguousarray(planes.T).view(f"<u{width}").reshape(m).astype(np.uint64)
    return ((z >> np.uint64(1)).astype(np.int64)) ^ (-(z & np.uint64(1)).astype(np.int64))


def _restore_numpy(
    payload: bytes | memoryview,
    width: int,
    n: int,
    order: int,
    init: list[int],
    zstd: bool | None,
) -> IntArray:
    """The ``n`` quantised integers of a channel: unpack, then undo ``order`` differences."""
    ints = _unpack(payload, width, n - order, zstd)
    for first in reversed(init):
        ints = np.concatenate(([first], first + np.cumsum(ints)))
    return ints


def _restore_loop(raw: npt.NDArray[np.uint8], width: int, n: int, order: int, i0: int,
                  i1: int) -> IntArray:  # fmt: skip
    """Compiled body of :func:`_restore` (byte planes -> zig-zag -> integrate), one pass."""
    m = n - order
    out = np.empty(n, dtype=np.int64)
    if order >= 1:
        out[0] = i0
    prev = i0
    step = i1
    for j in range(m):
        z = np.uint64(0)
        for b in range(width):
            z |= np.uint64(raw[b * m + j]) << np.uint64(8 * b)
        d = np.int64(z >> np.uint64(1)) ^ -np.int64(z & np.uint64(1))
        if order == 0:
            out[j] = d
        elif order == 1:
            prev += d
            out[j + 1] = prev
        else:
            if j == 0:
                out[1] = i0 + i1
                prev = i0 + i1
            step += d
            prev += step
            out[j + 2] = prev
    if order == 2 and m == 0 and n >= 2:
        out[1] = i0 + i1
    return out


_RESTORE: object = None


def _jit(fn: Any) -> Any:
    """``fn`` compiled by numba (cached on disk, GIL released), or False without numba or with
    its JIT disabled (the callers then use their numpy versions)."""
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a core dependency
        return False
    return False if numba.config.DISABLE_JIT else numba.njit(cache=True, nogil=True)(fn)


def _restore(payload: bytes | memoryview, width: int, n: int, order: int,
             init: list[int], zstd: bool | None) -> IntArray:  # fmt: skip
    """Quantised integers of one channel (numba kernel when available; numpy otherwise)."""
    global _RESTORE
    if _RESTORE is None:
        _RESTORE = _jit(_restore_loop)
    if not _RESTORE:
        return _restore_numpy(payload, width, n, order, init, zstd)
    raw = np.frombuffer(_inflate(payload, width * (n - order), zstd), dtype=np.uint8)
    i0 = init[0] if order >= 1 else 0
    i1 = init[1] if order >= 2 else 0
    return _RESTORE(raw, width, n, order, i0, i1)  # type: ignore[operator, no-any-return]


def _encode_channel(ints: IntArray) -> tuple[int, int, list[int], bytes]:
    """(order, width, initial integers, payload) for the delta order 0..2 with the smallest
    mean log2(1 + |d|) (an entropy proxy: within 0.5 % of trying all three, half the time)."""
    d = ints
    init: list[int] = []
    best: tuple[float, int, list[int], IntArray] | None = None
    for order in range(min(2, ints.shape[0]) + 1):
        if order:
            init = [*init, int(d[0])]
            d = np.diff(d)
        cost = float(np.mean(np.log2(1.0 + np.abs(d)))) if d.size else 0.0
        if best is None or cost < best[0]:
            best = (cost, order, list(init), d)
    assert best is not None
    _, order, first, diffs = best
    width, payload = _pack(diffs)
    return order, width, first, payload


def _fill_nan(values: FloatArray) -> tuple[FloatArray, npt.NDArray[np.bool_] | None]:
    """Carry the last measured value over NaNs (the first measured one backwards)."""
    mask = np.isnan(values)
    if not bool(mask.any()):
        return values, None
    idx = np.where(mask, 0, np.arange(values.shape[0]))
    np.maximum.accumulate(idx, out=idx)
    filled = values[idx]
    first = int(np.argmax(~mask))
    filled[:first] = values[first]
    return filled, mask


def _compress(data: bytes) -> bytes:
    if _zstd is not None:
        out: bytes = _zc().compress(data)
        return out
    comp = zlib.compressobj(_LEVEL, zlib.DEFLATED, -15)
    return comp.compress(data) + comp.flush()


def _encode_columns_numpy(ints: IntArray) -> list[tuple[int, int, list[int], bytes]]:
    """:func:`_encode_channel` of every row of ``ints`` (shape (columns, n)) at once, but not
    compressed (the byte-shuffled planes): the numpy path of :func:`_encode_columns`. The
    orders' costs, zig-zag and widths are computed for all rows together; rows of equal
    (order, width) are narrowed and byte-shuffled together."""
    rows, n = ints.shape
    diffs = [ints]
    for _ in range(min(2, n)):
        diffs.append(np.diff(diffs[-1], axis=1))
    costs = np.zeros((len(diffs), rows))
    for order, d in enumerate(diffs):
        if d.shape[1]:
            costs[order] = np.mean(np.log2(1.0 + np.abs(d)), axis=1)
    best = np.argmin(costs, axis=0)  # the first minimum: the lowest order on ties
    out: list[tuple[int, int, list[int], bytes] | None] = [None] * rows
    for order in np.unique(best).tolist():
        sel = np.flatnonzero(best == order)
        d = diffs[order][sel]
        z = ((d << 1) ^ (d >> 63)).astype(np.uint64)
        top = z.max(axis=1) if z.shape[1] else np.zeros(sel.shape[0], np.uint64)
        width = np.where(top < 2**8, 1, np.where(top < 2**16, 2, np.where(top < 2**32, 4, 8)))
        init = [diffs[k][sel, 0].tolist() for k in range(order)]
        for w in np.unique(width).tolist():
            pick = np.flatnonzero(width == w)
            planes = z[pick].astype(f"<u{w}").view(np.uint8).reshape(pick.shape[0], -1, w)
            planes = planes.transpose(0, 2, 1)  # (row, byte, sample): byte-shuffled rows
            for j, i in enumerate(pick.tolist()):
                payload = planes[j].tobytes()
                out[int(sel[i])] = (order, w, [init[k][i] for k in range(order)], payload)
    return [o for o in out if o is not None]


def _encode_loop(
    ints: IntArray, planes: npt.NDArray[np.uint8], meta: IntArray, cost_samples: int
) -> None:
    """Compiled body of :func:`_encode_columns`: per row of ``ints``, the delta orders' costs
    (as :func:`_encode_channel`, but on every ``stride``-th sample only: at most about
    ``cost_samples``; the log2 is most of the kernel's time), then zig-zag, width and
    byte planes of the chosen order in ``planes[row, :width * m]``; ``meta[row]`` = (order,
    width, i0, i1, m)."""
    rows, n = ints.shape
    stride = max(1, -(-n // cost_samples))
    z = np.empty(n, dtype=np.uint64)
    for r in range(rows):
        x = ints[r]
        c0 = c1 = c2 = 0.0
        k0 = k1 = k2 = 0
        for j in range(0, n, stride):
            v = x[j]
            c0 += math.log2(1.0 + abs(v))
            k0 += 1
            if j >= 1:
                d1 = v - x[j - 1]
                c1 += math.log2(1.0 + abs(d1))
                k1 += 1
                if j >= 2:
                    d2 = d1 - (x[j - 1] - x[j - 2])
                    c2 += math.log2(1.0 + abs(d2))
                    k2 += 1
        best = 0
        cost = c0 / k0 if k0 > 0 else 0.0
        if n >= 1:
            cc = c1 / k1 if k1 > 0 else 0.0
            if cc < cost:
                best, cost = 1, cc
        if n >= 2:
            cc = c2 / k2 if k2 > 0 else 0.0
            if cc < cost:
                best, cost = 2, cc
        m = n - best
        top = np.uint64(0)
        for j in range(m):
            if best == 0:
                d = x[j]
            elif best == 1:
                d = x[j + 1] - x[j]
            else:
                d = x[j + 2] - 2 * x[j + 1] + x[j]
            zz = np.uint64((d << 1) ^ (d >> 63))
            z[j] = zz
            if zz > top:
                top = zz
        width = 1 if top < 256 else 2 if top < 65536 else 4 if top < 4294967296 else 8
        for b in range(width):
            shift = np.uint64(8 * b)
            for j in range(m):
                planes[r, b * m + j] = np.uint8((z[j] >> shift) & np.uint64(255))
        meta[r, 0] = best
        meta[r, 1] = width
        meta[r, 2] = x[0] if best >= 1 else 0
        meta[r, 3] = x[1] - x[0] if best >= 2 else 0
        meta[r, 4] = m


_ENCODE: object = None
_COST_SAMPLES = 512  # samples of a row the delta order's cost is estimated on
_COST_SAMPLES_SMALL = 64  # the same for a one-frame (small, soon compacted) chunk


def _encode_columns(
    ints: IntArray, cost_samples: int = _COST_SAMPLES
) -> list[tuple[int, int, list[int], bytes]]:
    """(order, width, initial integers, byte-shuffled planes, not compressed) of every row of
    ``ints`` (shape (columns, n)): one compiled pass per row (numba; the vectorised numpy
    :func:`_encode_columns_numpy` otherwise, same choice of order up to rounding ties)."""
    global _ENCODE
    if _ENCODE is None:
        _ENCODE = _jit(_encode_loop)
    if not _ENCODE:
        return _encode_columns_numpy(ints)
    rows, n = ints.shape
    planes = np.empty((rows, 8 * n), dtype=np.uint8)
    meta = np.empty((rows, 5), dtype=np.int64)
    _ENCODE(np.ascontiguousarray(ints), planes, meta, cost_samples)  # type: ignore[operator]
    out = []
    for r, (order, width, i0, i1, m) in enumerate(meta.tolist()):
        out.append((order, width, [i0, i1][:order], planes[r, : width * m].tobytes()))
    return out


def encode_chunk(block: SampleBlock, *, one_frame: bool = False, checked: bool = False) -> bytes:
    """Encode a block into one blob (see the module docstring for the layout). ``one_frame``:
    all payloads in one compressed frame (header flag bit 1), for the small chunks that ingest
    writes per batch and compacts soon: one compressor call instead of one per channel, but a
    query decompresses every channel of it. ``checked``: the caller has validated ``block``."""
    if not checked:
        block.validate()
    n = block.n
    if n == 0:
        raise CodecError("seq", "a chunk needs at least one sample")
    t_q = CHANNEL_BY_NAME["t"].quantum
    names = sorted(block.values, key=lambda k: CHANNEL_BY_NAME[k].id)
    raw = np.empty((len(names), n), dtype=np.float64)
    for i, name in enumerate(names):
        raw[i] = block.values[name]
    nan = np.isnan(raw)
    if bool(nan.any()):
        measured = np.asarray(~nan.all(axis=1))  # a channel never measured is not stored
        if not bool(measured.all()):
            names = [k for k, m in zip(names, measured, strict=True) if bool(m)]
            raw, nan = raw[measured], nan[measured]
    masks: list[npt.NDArray[np.bool_] | None] = [None] * len(names)
    for i in np.flatnonzero(nan.any(axis=1)).tolist():
        raw[i], masks[i] = _fill_nan(raw[i])
    chans = [CHANNEL_BY_NAME[k] for k in names]
    quanta = np.array([ch.quantum for ch in chans], dtype=np.float64)
    ints = np.empty((2 + len(names), n), dtype=np.int64)
    ints[0] = block.seq
    ints[1] = _quantise("t", block.t, t_q)
    if names:
        scaled = raw / quanta[:, None]
        bad = ~np.isfinite(scaled).all(axis=1)
        if bool(bad.any()):
            raise CodecError(names[int(np.argmax(bad))], "must be finite")
        big = np.abs(scaled).max(axis=1) >= _LIMIT
        if bool(big.any()):
            i = int(np.argmax(big))
            raise CodecError(names[i], f"magnitude too large for a quantum of {quanta[i]:g}")
        ints[2:] = np.rint(scaled)
        big = np.abs(ints[2:]).max(axis=1) >= _LIMIT
        if bool(big.any()):
            raise CodecError(names[int(np.argmax(big))], "magnitude too large to store")
    ids = [0, 1, *(ch.id for ch in chans)]
    qs = [1.0, t_q, *quanta.tolist()]
    all_masks = [None, None, *masks]
    hflags = (_ZSTD if _zstd is not None else 0) | (_FRAME if one_frame else 0)
    version = CODEC_VERSION if one_frame else _VERSION_PER_CHANNEL
    directory = [_HEADER.pack(_MAGIC, version, hflags, n, len(ids))]
    payloads: list[bytes] = []
    compress = (lambda b: b) if one_frame else _zc().compress if _zstd is not None else _compress
    for cid, quantum, mask, (order, width, init, planes) in zip(
        ids,
        qs,
        all_masks,
        _encode_columns(ints, _COST_SAMPLES_SMALL if one_frame else _COST_SAMPLES),
        strict=True,
    ):
        flags = _HAS_NAN if mask is not None else 0
        payload = compress(planes)
        packed = compress(np.packbits(mask).tobytes()) if mask is not None else b""
        i0, i1 = [*init, 0, 0][:2]
        directory.append(
            _ENTRY.pack(cid, order, width, flags, quantum, i0, i1, len(payload), len(packed))
        )
        payloads.append(payload)
        payloads.append(packed)
    if one_frame:
        return b"".join(directory) + _compress(b"".join(payloads))
    return b"".join(directory) + b"".join(payloads)


def decode_chunk(blob: bytes, channels: Iterable[str] | None = None) -> SampleBlock:
    """Decode ``blob``; ``channels`` limits the decoded data channels (``seq`` and ``t`` are
    always decoded). Channels absent from the chunk are absent from the result."""
    try:
        magic, version, hflags, n, count = _HEADER.unpack_from(blob, 0)
    except struct.error as exc:
        raise CodecError("blob", "truncated header") from exc
    if magic != _MAGIC or version not in _VERSIONS:
        raise CodecError("blob", "not a version 1 or 2 telemetry chunk")
    if hflags & ~(_ZSTD | _FRAME):
        raise CodecError("blob", f"unknown header flags {hflags:#04x}")
    wanted = None
    if channels is not None:
        wanted = {CHANNEL_BY_NAME[c].id for c in channels if c in CHANNEL_BY_NAME}
    end_dir = _HEADER.size + count * _ENTRY.size
    if len(blob) < end_dir:
        raise CodecError("blob", "truncated directory")
    d = np.frombuffer(blob, dtype=_ENTRY_DTYPE, count=count, offset=_HEADER.size)
    sizes = d["length"].astype(np.int64) + d["mask"].astype(np.int64)
    zstd: bool | None = bool(hflags & _ZSTD)
    if hflags & _FRAME:  # one frame holds every payload, uncompressed: inflate it first
        total = int(sizes.sum())
        if total > count * (8 * n + (n + 7) // 8):  # more than any channel can hold
            raise CodecError("blob", "inconsistent directory")
        blob = _inflate(memoryview(blob)[end_dir:], total, zstd)
        zstd, end_dir = None, 0
    starts = end_dir + np.concatenate(([0], np.cumsum(sizes)[:-1])) if count else sizes
    if count and int(starts[-1] + sizes[-1]) > len(blob):
        raise CodecError("blob", "truncated payload")
    seq: IntArray | None = None
    t: FloatArray | None = None
    values: dict[str, FloatArray] = {}
    view = memoryview(blob)
    ids = d["id"].tolist()
    for k, cid in enumerate(ids):
        if cid > 1 and cid not in (CHANNEL_BY_ID if wanted is None else wanted):
            continue  # not asked for (or written by a newer codec revision)
        order, width = int(d["order"][k]), int(d["width"][k])
        if order > n or order > 2 or width not in (1, 2, 4, 8):
            raise CodecError("blob", "inconsistent directory")
        start, length = int(starts[k]), int(d["length"][k])
        init = [int(d["i0"][k]), int(d["i1"][k])][:order]
        ints = _restore(view[start : start + length], width, n, order, init, zstd)
        quantum = float(d["quantum"][k])
        if cid == 0:
            seq = ints
        elif cid == 1:
            t = ints.astype(np.float64) * quantum
        else:
            vals = ints.astype(np.float64) * quantum
            mask_len = int(d["mask"][k])
            if mask_len:
                mask_bytes = (n + 7) // 8
                packed = _inflate(
                    view[start + length : start + length + mask_len], mask_bytes, zstd
                )
                bits = np.unpackbits(np.frombuffer(packed, np.uint8))
                vals[bits[:n].astype(bool)] = np.nan
            values[CHANNEL_BY_ID[cid].name] = vals
    if seq is None or t is None:
        raise CodecError("blob", "chunk lacks seq or t")
    return SampleBlock(seq, t, values)


def blob_version(blob: bytes) -> int:
    """The codec version in ``blob``'s header (what a chunk row records): 1 for a per-channel
    blob, 2 for a one-frame blob (module docstring, "Versions")."""
    if len(blob) < _HEADER.size or blob[:4] != _MAGIC:
        raise CodecError("blob", "not a telemetry chunk")
    return int(blob[4])


def channel_names(block: SampleBlock | Mapping[str, object]) -> frozenset[str]:
    """The data channel names present in a block (or a mapping of channels)."""
    return frozenset(block.values if isinstance(block, SampleBlock) else block)
