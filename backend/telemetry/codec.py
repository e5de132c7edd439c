"""Compact, chunked telemetry codec (pure numpy + zlib; no database).

A chunk holds ``n`` consecutive samples (control ticks) of a set of channels
(:mod:`backend.telemetry.channels`). Each channel is stored independently, so a query decodes
only the channels it needs:

1. quantise: ``k = rint(value / quantum)`` (int64; the quantum is the channel's resolution);
2. delta-encode of order 0, 1 or 2 (the one with the smallest entropy estimate; the first
   ``order`` integers are kept verbatim in the directory);
3. zig-zag map to unsigned, narrow to the smallest width (1, 2, 4 or 8 bytes) that holds it,
   byte-shuffle (all low bytes, then all next bytes, ...);
4. raw DEFLATE (zlib, no wrapper).

NaN means "not measured": a channel that is NaN throughout is not stored at all; otherwise the
NaN positions are kept as a deflated bit mask (values there are carried forward before the
delta step, so they cost almost nothing). Infinities are refused.

Blob layout, little endian (codec version 1)::

    header     "<4sBBIH"  magic b"PNTM", version, flags (0), n, channel count
    directory  per channel "<BBBBd" id, order, width, flags, quantum; then ``order`` x "<q"
               initial integers; then "<I" payload length; if flags & 1 "<I" mask length
    payloads   concatenated in directory order (each channel's payload, then its NaN mask)

Decoding reproduces every value to within half its quantum (exactly for integer channels).
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from backend.telemetry.channels import CHANNEL_BY_ID, CHANNEL_BY_NAME

__all__ = [
    "CODEC_VERSION",
    "CodecError",
    "SampleBlock",
    "decode_chunk",
    "encode_chunk",
]

CODEC_VERSION = 1
_MAGIC = b"PNTM"
_HEADER = struct.Struct("<4sBBIH")
_ENTRY = struct.Struct("<BBBBd")
_HAS_NAN = 1
_INIT = struct.Struct("<q")
_LEN = struct.Struct("<I")
_LIMIT = 2**61  # quantised magnitudes above this could overflow second differences
_LEVEL = 6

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
    return width, _deflate(narrow.view(np.uint8).reshape(-1, width).T.tobytes())


def _unpack(payload: bytes, width: int, m: int) -> IntArray:
    try:
        raw = zlib.decompress(payload, -15)
    except zlib.error as exc:
        raise CodecError("blob", f"corrupt payload: {exc}") from None
    if len(raw) != width * m:
        raise CodecError("blob", f"payload has {len(raw)} bytes, expected {width * m}")
    planes = np.frombuffer(raw, dtype=np.uint8).reshape(width, m)
    z = np.ascontiguousarray(planes.T).view(f"<u{width}").reshape(m).astype(np.uint64)
    return ((z >> np.uint64(1)).astype(np.int64)) ^ (-(z & np.uint64(1)).astype(np.int64))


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


def _deflate(data: bytes) -> bytes:
    comp = zlib.compressobj(_LEVEL, zlib.DEFLATED, -15)
    return comp.compress(data) + comp.flush()


def encode_chunk(block: SampleBlock) -> bytes:
    """Encode a validated block into one blob (see the module docstring for the layout)."""
    block.validate()
    n = block.n
    if n == 0:
        raise CodecError("seq", "a chunk needs at least one sample")
    t_q = CHANNEL_BY_NAME["t"].quantum
    columns: list[tuple[int, float, IntArray, npt.NDArray[np.bool_] | None]] = [
        (0, 1.0, block.seq, None),
        (1, t_q, _quantise("t", block.t, t_q), None),
    ]
    for name in sorted(block.values, key=lambda k: CHANNEL_BY_NAME[k].id):
        ch = CHANNEL_BY_NAME[name]
        raw = block.values[name]
        if n and bool(np.all(np.isnan(raw))):
            continue  # not measured at all: not stored
        filled, mask = _fill_nan(raw)
        columns.append((ch.id, ch.quantum, _quantise(name, filled, ch.quantum), mask))
    directory = [_HEADER.pack(_MAGIC, CODEC_VERSION, 0, n, len(columns))]
    payloads: list[bytes] = []
    for cid, quantum, ints, mask in columns:
        order, width, init, payload = _encode_channel(ints)
        flags = _HAS_NAN if mask is not None else 0
        directory.append(_ENTRY.pack(cid, order, width, flags, quantum))
        directory.extend(_INIT.pack(v) for v in init)
        directory.append(_LEN.pack(len(payload)))
        payloads.append(payload)
        if mask is not None:
            packed = _deflate(np.packbits(mask).tobytes())
            directory.append(_LEN.pack(len(packed)))
            payloads.append(packed)
    return b"".join(directory) + b"".join(payloads)


def decode_chunk(blob: bytes, channels: Iterable[str] | None = None) -> SampleBlock:
    """Decode ``blob``; ``channels`` limits the decoded data channels (``seq`` and ``t`` are
    always decoded). Channels absent from the chunk are absent from the result."""
    try:
        magic, version, _flags, n, count = _HEADER.unpack_from(blob, 0)
    except struct.error as exc:
        raise CodecError("blob", "truncated header") from exc
    if magic != _MAGIC or version != CODEC_VERSION:
        raise CodecError("blob", f"not a version {CODEC_VERSION} telemetry chunk")
    wanted = None if channels is None else set(channels)
    pos = _HEADER.size
    entries: list[tuple[int, int, int, float, list[int], int, int]] = []
    try:
        for _ in range(count):
            cid, order, width, flags, quantum = _ENTRY.unpack_from(blob, pos)
            pos += _ENTRY.size
            init = [_INIT.unpack_from(blob, pos + i * _INIT.size)[0] for i in range(order)]
            pos += order * _INIT.size
            (length,) = _LEN.unpack_from(blob, pos)
            pos += _LEN.size
            mask_len = 0
            if flags & _HAS_NAN:
                (mask_len,) = _LEN.unpack_from(blob, pos)
                pos += _LEN.size
            entries.append((cid, order, width, quantum, init, length, mask_len))
    except struct.error as exc:
        raise CodecError("blob", "truncated directory") from exc
    seq: IntArray | None = None
    t: FloatArray | None = None
    values: dict[str, FloatArray] = {}
    for cid, order, width, quantum, init, length, mask_len in entries:
        payload = blob[pos : pos + length]
        mask_blob = blob[pos + length : pos + length + mask_len]
        pos += length + mask_len
        ch = CHANNEL_BY_ID.get(cid)
        if ch is None:
            continue  # written by a newer codec revision: skip what we do not know
        if cid > 1 and wanted is not None and ch.name not in wanted:
            continue
        ints = _unpack(payload, width, n - order)
        for first in reversed(init):
            ints = np.concatenate(([first], first + np.cumsum(ints)))
        if cid == 0:
            seq = ints.astype(np.int64)
        elif cid == 1:
            t = ints.astype(np.float64) * quantum
        else:
            vals = ints.astype(np.float64) * quantum
            if mask_len:
                try:
                    packed = zlib.decompress(mask_blob, -15)
                except zlib.error as exc:
                    raise CodecError("blob", f"corrupt NaN mask: {exc}") from None
                bits = np.unpackbits(np.frombuffer(packed, np.uint8))
                vals[bits[:n].astype(bool)] = np.nan
            values[ch.name] = vals
    if seq is None or t is None:
        raise CodecError("blob", "chunk lacks seq or t")
    return SampleBlock(seq, t, values)


def channel_names(block: SampleBlock | Mapping[str, object]) -> frozenset[str]:
    """The data channel names present in a block (or a mapping of channels)."""
    return frozenset(block.values if isinstance(block, SampleBlock) else block)
