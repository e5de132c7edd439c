"""Small, byte-bounded LRUs of telemetry columns: decoded FULL chunks for plot queries
(:data:`decoded_columns`), and the samples of the small chunks ingest wrote lately, for their
compaction (:data:`recent_small`).

The console polls the telemetry window of a running session every few seconds; below the
summary threshold (:data:`backend.telemetry.service.SUMMARY_FROM`) every poll would decode the
same chunks again. A stored chunk is never rewritten: ingest compacts small chunks into new
ones (new ids) and deletes them, and a chunk id (uuid4) is never reused. So the decoded ``t``
and channel columns of a chunk can be kept by chunk id: full chunks, and also the small
chunks of a running session's tail, which ingest discards from the cache when it compacts
them (in another server process they just age out). Decoded summaries of full chunks are
kept the same way (``"summary:" + channel``).

The cache holds at most :data:`MAX_BYTES` of array data (float64 columns of 2048 samples,
16 KiB each: 32 MiB is the ``t`` and 4 plot channels of ~400 full chunks, e.g. 20 running
sessions of 32k samples), evicting the least recently used chunks, so the server's memory
stays flat.
:data:`recent_small` (at most :data:`RECENT_MAX_BYTES`, ~16 robots' tails of 2047 samples of
21 columns need 7 MiB) holds each small chunk's samples as encoded; compaction takes them from
there instead of decoding the blobs (a miss, e.g. a chunk written by another server process or
before a restart, decodes the blob as before), and forgets the chunks it compacted. A chunk
whose transaction rolled back is never looked up (lookups are for ids the database listed).

The arrays are read-only and shared between requests (thread-safe: one lock around the map).
Keys are only looked up for chunk ids a clinic-scoped query has just listed, so a cached column
is never shown to another clinic. A chunk deleted from the database simply ages out.
"""

from __future__ import annotations

import threading
import uuid
from collections import OrderedDict
from collections.abc import Mapping
from typing import Any

import numpy.typing as npt

__all__ = ["MAX_BYTES", "RECENT_MAX_BYTES", "ColumnCache", "decoded_columns", "recent_small"]

MAX_BYTES = 32 * 2**20
RECENT_MAX_BYTES = 16 * 2**20
_ABSENT_BYTES = 64  # bookkeeping charged for a "channel not in this chunk" entry

# float64 columns (int64 for seq and summaries); None: the chunk does not store that channel
Column = npt.NDArray[Any] | None


class ColumnCache:
    """LRU of chunks' columns (``chunk id -> {channel: column}``, least recently used chunk
    evicted first) holding at most ``max_bytes`` of arrays."""

    def __init__(self, max_bytes: int = MAX_BYTES) -> None:
        self.max_bytes = max_bytes
        self.bytes = 0
        self.hits = 0
        self.misses = 0
        self._map: OrderedDict[uuid.UUID, dict[str, Column]] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        """The number of columns held."""
        return sum(len(e) for e in self._map.values())

    def get_chunk(self, chunk_id: uuid.UUID, names: tuple[str, ...]) -> list[Column] | None:
        """The columns ``names`` of a chunk if ALL are cached (marked recently used), else
        None."""
        with self._lock:
            entry = self._map.get(chunk_id)
            if entry is None:
                self.misses += 1
                return None
            try:
                out = [entry[name] for name in names]
            except KeyError:
                self.misses += 1
                return None
            self._map.move_to_end(chunk_id)
            self.hits += 1
        return out

    def put_chunk(self, chunk_id: uuid.UUID, columns: Mapping[str, Column]) -> None:
        """Keep the decoded ``columns`` of a chunk (a copy is not made: the arrays are made
        read-only), evicting the least recently used chunks beyond ``max_bytes``."""
        with self._lock:
            m = self._map
            entry = m.get(chunk_id)
            if entry is None:
                entry = m[chunk_id] = {}
            else:
                m.move_to_end(chunk_id)
            for name, col in columns.items():
                if name in entry:
                    continue
                if col is not None:
                    col.flags.writeable = False
                entry[name] = col
                self.bytes += _size(col)
            while self.bytes > self.max_bytes and m:
                _, old = m.popitem(last=False)
                self.bytes -= sum(_size(c) for c in old.values())

    def discard(self, chunk_id: uuid.UUID) -> None:
        """Forget a chunk's columns (if cached)."""
        with self._lock:
            old = self._map.pop(chunk_id, None)
            if old is not None:
                self.bytes -= sum(_size(c) for c in old.values())

    def clear(self) -> None:
        with self._lock:
            self._map.clear()
            self.bytes = 0


def _size(col: Column) -> int:
    return _ABSENT_BYTES if col is None else int(col.nbytes)


decoded_columns = ColumnCache()  # the process's cache (one per server process)
# the samples of the small chunks this process wrote lately, by chunk id (columns "seq", "t" and
# the stored channels, as given to the encoder: quantising them again gives the stored integers),
# so that compaction does not decode them again (see backend.telemetry.service.store_batch)
recent_small = ColumnCache(RECENT_MAX_BYTES)
