"""Durable telemetry spool on the controller: every batch is committed to a local SQLite file
(WAL, synchronous=FULL) before it is sent, and deleted only when the server acknowledges it.
After a crash or a lost link, :meth:`Spool.pending` replays what was not acknowledged, in order.

The spool stores encoded protocol messages (msgpack bytes of a TelemetryBatch), so a replay sends
byte-identical batches with the same sequence numbers and the server's idempotent store dedupes.
"""

from __future__ import annotations

import sqlite3
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Spool", "SpoolError", "SpoolStats"]

_SCHEMA = """
CREATE TABLE IF NOT EXISTS batch (
    session_id TEXT NOT NULL,
    seq_start INTEGER NOT NULL,
    n INTEGER NOT NULL,
    payload BLOB NOT NULL,
    PRIMARY KEY (session_id, seq_start)
) WITHOUT ROWID;
CREATE TABLE IF NOT EXISTS watermark (
    session_id TEXT PRIMARY KEY,
    last_seq INTEGER NOT NULL
) WITHOUT ROWID;
"""


class SpoolError(RuntimeError):
    """The spool file cannot be opened or written (disk full, permissions)."""


@dataclass(frozen=True, slots=True)
class SpoolStats:
    batches: int
    samples: int
    sessions: int


class Spool:
    """A durable FIFO of telemetry batches per session. Thread-safe."""

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(self.path, check_same_thread=False, isolation_level=None)
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=FULL")
            self._db.execute("PRAGMA busy_timeout=5000")
            self._db.executescript(_SCHEMA)
        except (OSError, sqlite3.Error) as exc:
            raise SpoolError(f"cannot open telemetry spool {self.path}: {exc}") from None
        self._lock = threading.Lock()

    def append(self, session_id: str, seq_start: int, n: int, payload: bytes) -> None:
        """Commit one encoded batch. Re-appending the same (session, seq_start) is a no-op.
        The session's high-water mark (:meth:`last_seq`) is committed with it."""
        try:
            with self._lock:
                self._db.execute("BEGIN IMMEDIATE")
                try:
                    self._db.execute(
                        "INSERT OR IGNORE INTO batch (session_id, seq_start, n, payload)"
                        " VALUES (?, ?, ?, ?)",
                        (session_id, seq_start, n, payload),
                    )
                    self._db.execute(
                        "INSERT INTO watermark (session_id, last_seq) VALUES (?, ?)"
                        " ON CONFLICT(session_id) DO UPDATE SET"
                        " last_seq = MAX(last_seq, excluded.last_seq)",
                        (session_id, seq_start + n - 1),
                    )
                    self._db.execute("COMMIT")
                except BaseException:
                    self._db.execute("ROLLBACK")
                    raise
        except sqlite3.Error as exc:
            raise SpoolError(f"cannot write telemetry spool {self.path}: {exc}") from None

    def last_seq(self, session_id: str) -> int:
        """The highest sequence number ever spooled for the session (acknowledged or not), -1
        if none: a restarted controller continues a session's numbering after it."""
        with self._lock:
            row = self._db.execute(
                "SELECT last_seq FROM watermark WHERE session_id = ?", (session_id,)
            ).fetchone()
        return -1 if row is None else int(row[0])

    def ack(self, session_id: str, through_seq: int) -> int:
        """Forget every batch of the session whose last sample is <= through_seq. Returns the
        number of batches removed."""
        with self._lock:
            cur = self._db.execute(
                "DELETE FROM batch WHERE session_id = ? AND seq_start + n - 1 <= ?",
                (session_id, through_seq),
            )
            return cur.rowcount

    def pending(
        self, session_id: str | None = None, *, after: int = -1, limit: int | None = None
    ) -> Iterator[tuple[str, int, int, bytes]]:
        """(session_id, seq_start, n, payload) of every unacknowledged batch, oldest first.

        With a ``session_id``: only batches with ``seq_start > after``, at most ``limit`` of them
        (pages, so a long outage is replayed without loading it all in memory)."""
        with self._lock:
            if session_id is not None and (after >= 0 or limit is not None):
                rows = self._db.execute(
                    "SELECT session_id, seq_start, n, payload FROM batch"
                    " WHERE session_id = ? AND seq_start > ? ORDER BY seq_start LIMIT ?",
                    (session_id, after, -1 if limit is None else limit),
                ).fetchall()
            elif session_id is None:
                rows = self._db.execute(
                    "SELECT session_id, seq_start, n, payload FROM batch"
                    " ORDER BY session_id, seq_start"
                ).fetchall()
            else:
                rows = self._db.execute(
                    "SELECT session_id, seq_start, n, payload FROM batch WHERE session_id = ?"
                    " ORDER BY seq_start",
                    (session_id,),
                ).fetchall()
        yield from rows

    def status(self) -> list[tuple[str, int, int]]:
        """Per session: (session_id, first unacknowledged seq, last seq)."""
        with self._lock:
            rows = self._db.execute(
                "SELECT session_id, MIN(seq_start), MAX(seq_start + n - 1) FROM batch"
                " GROUP BY session_id ORDER BY session_id"
            ).fetchall()
        return [(str(s), int(a), int(b)) for s, a, b in rows]

    def stats(self) -> SpoolStats:
        with self._lock:
            b, s, n = self._db.execute(
                "SELECT COUNT(*), COALESCE(SUM(n), 0), COUNT(DISTINCT session_id) FROM batch"
            ).fetchone()
        return SpoolStats(batches=int(b), samples=int(s), sessions=int(n))

    def close(self) -> None:
        with self._lock:
            self._db.close()
