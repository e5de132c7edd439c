"""Telemetry exports of one session, streamed: CSV and Parquet.

Both read the session's chunks a few at a time on a read session of their own (the request's
session is closed before a streamed body is sent), decode them and emit rows in ``seq`` order,
so memory stays bounded by :data:`CHUNKS_PER_STEP` chunks whatever the session's length.

- CSV: header ``seq,t_s,<channel>_<unit>...`` (SI units; channel ids order), one row per
  sample, empty cells for "not measured" (NaN). Only numbers are written, so no cell can start
  a spreadsheet formula.
- Parquet (pyarrow): ``seq`` int64, ``t`` and every channel float64 (NaN = not measured), one
  row group per step, the unit of each column in its field metadata, the session id in the
  file metadata. The file is written into a buffer that is flushed to the client after every
  row group; only the footer waits for the end.

:func:`safe_filename` checks an optional client-chosen file name (no path, no traversal, no
header injection).
"""

from __future__ import annotations

import io
import re
import uuid
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from backend.core.db import Database
from backend.telemetry.channels import CHANNEL_BY_ID, CHANNEL_BY_NAME
from backend.telemetry.codec import SampleBlock, decode_chunk

__all__ = [
    "CHUNKS_PER_STEP",
    "FilenameError",
    "csv_stream",
    "export_channels",
    "parquet_stream",
    "safe_filename",
]

CHUNKS_PER_STEP = 16  # 2048-sample chunks: ~33 k rows per step
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,99}$")


class FilenameError(ValueError):
    """A requested download file name is not acceptable (says why)."""


def safe_filename(name: str | None, default: str, ext: str) -> str:
    """``name`` if it is a plain file name ending in ``.ext`` (letters, digits, ``_.-``, at
    most 100 characters, no ``..``, no path separator), else :class:`FilenameError`; ``default``
    when None."""
    if name is None:
        return default
    if "/" in name or "\\" in name or ".." in name or not _NAME.fullmatch(name):
        raise FilenameError(
            "use letters, digits, '_', '.' and '-' only (no path, no '..', at most 100 "
            "characters, starting with a letter or digit)"
        )
    if not name.lower().endswith("." + ext):
        raise FilenameError(f"must end with .{ext}")
    return name


def export_channels(masks: Sequence[int], wanted: Sequence[str] | None = None) -> list[str]:
    """Data channels present in any chunk (bit masks), in channel id order (``wanted``
    restricts them)."""
    union = 0
    for m in masks:
        union |= m
    names = [CHANNEL_BY_ID[i].name for i in sorted(CHANNEL_BY_ID) if union >> i & 1]
    names = [n for n in names if n not in ("seq", "t")]
    if wanted is not None:
        names = [n for n in names if n in set(wanted)]
    return names


def _blocks(
    database: Database, clinic_id: uuid.UUID, index: Sequence[tuple[Any, int]], names: list[str]
) -> Iterator[SampleBlock]:
    from backend.reports.repository import chunk_blobs

    for k in range(0, len(index), CHUNKS_PER_STEP):
        ids = [i for i, _ in index[k : k + CHUNKS_PER_STEP]]
        with database.reader() as db:
            blobs = chunk_blobs(db, clinic_id, ids)
            db.rollback()
        for blob in blobs:
            b = decode_chunk(blob, names)
            for n in names:
                if n not in b.values:
                    b.values[n] = np.full(b.n, np.nan)
            yield b


def _header(names: list[str]) -> str:
    cols = ["seq", "t_s"] + [f"{n}_{CHANNEL_BY_NAME[n].unit.replace('/', '_per_')}"
                             for n in names]
    return ",".join(c.replace("_1", "") if c.endswith("_1") else c for c in cols) + "\n"


def csv_stream(
    database: Database, clinic_id: uuid.UUID, index: Sequence[tuple[Any, int]], names: list[str]
) -> Iterator[bytes]:
    """CSV bytes of the session (see the module doc), a step of chunks at a time."""
    yield _header(names).encode()
    for b in _blocks(database, clinic_id, index, names):
        cols = [b.seq.astype(str), np.char.mod("%.6f", b.t)]
        for n in names:
            v = b.values[n]
            q = CHANNEL_BY_NAME[n].quantum
            digits = max(0, int(np.ceil(-np.log10(q)))) if q < 1 else 0
            s = np.char.mod(f"%.{digits}f", np.nan_to_num(v))
            cols.append(np.where(np.isnan(v), "", s))
        lines = cols[0]
        for c in cols[1:]:
            lines = np.char.add(np.char.add(lines, ","), c)
        yield ("\n".join(lines.tolist()) + "\n").encode()


class _Sink(io.RawIOBase):
    """A write-only stream collecting what pyarrow writes until :meth:`take`."""

    def __init__(self) -> None:
        self.parts: list[bytes] = []
        self.pos = 0

    def writable(self) -> bool:
        return True

    def write(self, b: Any) -> int:
        data = bytes(b)
        self.parts.append(data)
        self.pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self.pos

    def take(self) -> bytes:
        out, self.parts = b"".join(self.parts), []
        return out


def parquet_stream(
    database: Database,
    clinic_id: uuid.UUID,
    session_id: uuid.UUID,
    index: Sequence[tuple[Any, int]],
    names: list[str],
) -> Iterator[bytes]:
    """Parquet bytes of the session (see the module doc), one row group per step."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields = [pa.field("seq", pa.int64(), nullable=False),
              pa.field("t", pa.float64(), nullable=False, metadata={"unit": "s"})]
    fields += [pa.field(n, pa.float64(), metadata={"unit": CHANNEL_BY_NAME[n].unit})
               for n in names]
    schema = pa.schema(fields, metadata={"pneumarm.session_id": str(session_id),
                                         "pneumarm.units": "SI"})
    sink = _Sink()
    writer = pq.ParquetWriter(pa.PythonFile(sink, mode="w"), schema, compression="zstd")
    pending: list[SampleBlock] = []
    rows = 0

    def flush() -> bytes:
        blk = SampleBlock.concat(pending)
        arrays = [pa.array(blk.seq), pa.array(blk.t)] + [pa.array(blk.values[n]) for n in names]
        writer.write_table(pa.Table.from_arrays(arrays, schema=schema))
        pending.clear()
        return sink.take()

    for b in _blocks(database, clinic_id, index, names):
        pending.append(b)
        rows += b.n
        if rows >= CHUNKS_PER_STEP * 2048:
            rows = 0
            yield flush()
    if pending:
        yield flush()
    writer.close()
    yield sink.take()
