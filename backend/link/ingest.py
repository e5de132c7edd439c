"""Telemetry ingest of one robot link: decode -> store (idempotent) -> commit -> Ack.

The receive loop hands every validated :class:`TelemetryBatch` to :meth:`Ingestor.submit`
(never blocking); a worker task waits ``ingest_gather_s`` after a batch arrives, takes
everything queued by then (group commit, at most ``ingest_group_samples`` samples), waits for
the database's write turn (SQLite; awaited, no thread held), stores each session's samples with
one :func:`backend.telemetry.service.store_batch` call in a worker thread, commits ONE
transaction, and only then acknowledges each batch with ``Ack(ref_id=batch id, through_seq=...)``.

Gaps and order: the server stores whatever arrives (a batch after a gap gets its own chunk and
the missing one fills the gap when it comes) and acknowledges the *contiguous prefix* only:
``through_seq`` is the last seq of the gap-free run that starts at the session's first
expected seq on this link: the ``first_unacked_seq`` the controller announced in ``Hello``
for that session, else the first seq of the first batch received for it. The controller's spool
forgets batches up to ``through_seq`` (``Spool.ack``), so nothing that is not stored is ever
forgotten; a batch past a gap stays spooled until the gap is filled (a replay after a
reconnect fills it). A replay (same seqs) stores nothing twice and is acknowledged again.

A batch for a session that is still ``planned`` (the console's start is committing at that
moment) is retried for up to :data:`PLANNED_RETRY_S`; a batch for a session that is not this
robot's, or another clinic's, is answered with ``ErrorMsg(rejected)`` and not acknowledged.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import time
import uuid
from collections.abc import Awaitable, Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from backend.core.db import Database
from backend.core.errors import ConflictError, NotFoundError
from backend.link.mapping import RobotRef
from backend.telemetry.codec import CodecError, SampleBlock
from backend.telemetry.service import store_batch
from controller.protocol import (
    TELEMETRY_CHANNELS,
    TELEMETRY_DTYPES,
    Ack,
    ErrorMsg,
    Message,
    TelemetryBatch,
)

__all__ = ["Coverage", "Ingestor", "batch_to_block", "store_group"]

log = logging.getLogger("pneumarm.link.ingest")

PLANNED_RETRY_S = 3.0
_DATA = tuple(c for c in TELEMETRY_CHANNELS if c != "t")


def batch_to_block(batch: TelemetryBatch) -> SampleBlock:
    """A wire batch as a :class:`SampleBlock`: seq = seq_start .. seq_start + n - 1, ``t``
    float64 as sent (protocol v2), float32 channels widened to float64 (SI units unchanged)."""
    return _group_blocks([batch])


@dataclass
class Coverage:
    """Seq intervals of a session stored (committed) through this link, merged."""

    expected_start: int
    intervals: list[list[int]] = field(default_factory=list)

    def add(self, lo: int, hi: int) -> None:
        iv = self.intervals
        iv.append([lo, hi])
        iv.sort()
        merged: list[list[int]] = []
        for a, b in iv:
            if merged and a <= merged[-1][1] + 1:
                merged[-1][1] = max(merged[-1][1], b)
            else:
                merged.append([a, b])
        self.intervals = merged

    def through(self) -> int:
        """Last seq of the gap-free run from ``expected_start`` (``expected_start - 1`` if
        that seq is not stored yet)."""
        for a, b in self.intervals:
            if a <= self.expected_start <= b:
                return b
        return self.expected_start - 1


@dataclass
class _Outcome:
    ok: bool
    error: str = ""
    retry: bool = False
    stored: int = 0


def _group_blocks(batches: Sequence[TelemetryBatch]) -> SampleBlock:
    """The batches (by seq_start) as one block (see :func:`batch_to_block`): every data channel
    of every batch widened in one numpy call (the protocol checked each channel's length; the
    channels are rows of one (channels, n) array)."""
    bs = sorted(batches, key=lambda b: b.seq_start) if len(batches) > 1 else batches
    n = sum(b.n for b in bs)
    first = bs[0].seq_start
    if all(b.seq_start == a.seq_start + a.n for a, b in itertools.pairwise(bs)):
        seq = np.arange(first, first + n, dtype=np.int64)
    else:
        seq = np.concatenate(
            [np.arange(b.seq_start, b.seq_start + b.n, dtype=np.int64) for b in bs]
        )
    t_raw = b"".join(b.channels["t"] for b in bs)
    t = np.frombuffer(t_raw, dtype=TELEMETRY_DTYPES["t"]).astype(np.float64)
    raw = b"".join(b.channels[k] for k in _DATA for b in bs)
    data = np.frombuffer(raw, dtype="<f4").reshape(len(_DATA), n).astype(np.float64)
    return SampleBlock(seq, t, dict(zip(_DATA, data, strict=True)))


def store_group(
    database: Database, robot: RobotRef, groups: dict[str, list[TelemetryBatch]]
) -> dict[str, _Outcome]:
    """Store each session's batches and commit once. Blocking.

    One :func:`store_batch` per session: it checks the session (this robot's, started) and
    the samples before writing anything, so a rejected session needs no savepoint and the
    others' samples are committed. ``through=False``: the ack's ``through_seq`` comes from
    this link's :class:`Coverage`, not from the stored chunks."""
    out: dict[str, _Outcome] = {}
    with database.writer() as db:
        for sid, batches in groups.items():
            try:
                session_id = uuid.UUID(sid)
            except ValueError:
                out[sid] = _Outcome(False, f"session_id {sid!r} is not a UUID")
                continue
            try:
                res = store_batch(
                    db,
                    session_id,
                    _group_blocks(batches),
                    clinic_id=robot.clinic_id,
                    robot_id=robot.id,
                    through=False,
                )
                out[sid] = _Outcome(True, stored=res.stored)
            except NotFoundError as exc:
                out[sid] = _Outcome(False, str(exc))
            except ConflictError as exc:
                out[sid] = _Outcome(False, str(exc), retry=True)
            except CodecError as exc:
                out[sid] = _Outcome(False, str(exc))
        db.commit()
    return out


Sender = Callable[[Callable[[int], Message]], Awaitable[None]]


@dataclass
class _Item:
    batch: TelemetryBatch
    not_before: float = 0.0  # monotonic time before which a retry must wait
    first_try: float | None = None  # monotonic time of the first failed attempt


class Ingestor:
    """The ingest queue and worker of one link (see the module doc)."""

    def __init__(
        self,
        database: Database,
        robot: RobotRef,
        send: Sender,
        run_db: Callable[..., Awaitable[Any]],
        group_samples: int = 50_000,
        store: Callable[..., dict[str, _Outcome]] = store_group,
        *,
        gather_s: float = 0.0,
    ) -> None:
        self.database = database
        self.robot = robot
        self._send = send
        self._run_db = run_db
        self._store = store
        self.group_samples = group_samples
        self.gather_s = gather_s
        self._hurry = asyncio.Event()  # set: stop gathering, store what is queued now
        self._processing = False
        self.queue: asyncio.Queue[_Item] = asyncio.Queue()
        self.coverage: dict[str, Coverage] = {}
        self.samples_stored = 0
        self.batches_acked = 0
        self.connected = True

    def expect(self, session_id: str, first_unacked_seq: int) -> None:
        """The controller still holds ``session_id`` from ``first_unacked_seq`` on (Hello)."""
        cov = self.coverage.get(session_id)
        if cov is None:
            self.coverage[session_id] = Coverage(first_unacked_seq)
        else:
            cov.expected_start = min(cov.expected_start, first_unacked_seq)

    def submit(self, batch: TelemetryBatch) -> None:
        if batch.session_id not in self.coverage:
            self.coverage[batch.session_id] = Coverage(batch.seq_start)
        self.queue.put_nowait(_Item(batch))

    async def run(self) -> None:
        """The worker: until cancelled. After the first batch of a transaction arrives it waits
        ``gather_s`` for the robot's next batches to join (not when the group is full)."""
        while True:
            first = await self.queue.get()
            self._processing = True
            try:
                if self.gather_s > 0 and first.batch.n < self.group_samples:
                    with contextlib.suppress(TimeoutError):
                        await asyncio.wait_for(self._hurry.wait(), self.gather_s)
                await self._process(self._take(first))
            finally:
                self._processing = False

    async def settle(self, timeout: float = 5.0) -> None:
        """Return once what was queued before the call is stored (or ``timeout``): the gather
        wait is cut short. For work that reads the session's telemetry right after the robot
        reported its end (the session's summary)."""
        deadline = time.monotonic() + timeout
        self._hurry.set()
        try:
            while (self._processing or not self.queue.empty()) and time.monotonic() < deadline:
                await asyncio.sleep(0.01)
        finally:
            self._hurry.clear()

    async def drain(self) -> None:
        """Store everything still queued (the link is gone: nothing is acknowledged)."""
        self.connected = False
        deadline = time.monotonic() + PLANNED_RETRY_S + 1.0
        while not self.queue.empty() and time.monotonic() < deadline:
            await self._process(self._take(self.queue.get_nowait()))

    def _take(self, first: _Item) -> list[_Item]:
        items, total = [first], first.batch.n
        while total < self.group_samples:
            try:
                item = self.queue.get_nowait()
            except asyncio.QueueEmpty:
                break
            items.append(item)
            total += item.batch.n
        return items

    async def _process(self, items: list[_Item]) -> None:
        now = time.monotonic()
        ready = [it for it in items if it.not_before <= now]
        for it in items:  # retries not yet due go back to the queue
            if it.not_before > now:
                self.queue.put_nowait(it)
        if not ready:
            await asyncio.sleep(0.05)
            return
        groups: dict[str, list[TelemetryBatch]] = {}
        for it in ready:
            groups.setdefault(it.batch.session_id, []).append(it.batch)
        try:
            # SQLite: queue for this process's write turn without holding a thread (woken at
            # once, in order) instead of meeting the other writers in SQLite's busy handler,
            # which sleeps with back-off up to 100 ms (20 links then spend most of their time
            # asleep); no-op on PostgreSQL
            held = await self.database.acquire_turn(bulk=True)  # behind the requests
            try:
                outcomes = await self._run_db(self._store, self.database, self.robot, groups)
            finally:
                if held:
                    self.database.release_turn()
        except Exception as exc:  # the commit failed: nothing is acknowledged
            log.exception("telemetry ingest failed for robot %s", self.robot.serial)
            for it in ready:
                await self._error(
                    it.batch, "internal", f"telemetry not stored: {type(exc).__name__}"
                )
            return
        for sid, batches in groups.items():
            res = outcomes[sid]
            if res.ok:
                cov = self.coverage[sid]
                for b in batches:
                    cov.add(b.seq_start, b.seq_start + b.n - 1)
                self.samples_stored += res.stored
                through = cov.through()
                for b in batches:
                    await self._ack(b, through)
                continue
            for it in ready:
                if it.batch.session_id != sid:
                    continue
                first = it.first_try if it.first_try is not None else now
                if res.retry and now - first < PLANNED_RETRY_S:
                    self.queue.put_nowait(_Item(it.batch, now + 0.1, first))
                else:
                    await self._error(it.batch, "rejected", res.error)

    async def _ack(self, b: TelemetryBatch, through: int) -> None:
        self.batches_acked += 1
        if not self.connected:
            return
        with contextlib.suppress(ConnectionError):
            await self._send(
                lambda i: Ack(id=i, ref_id=b.id, session_id=b.session_id, through_seq=through)
            )

    async def _error(self, b: TelemetryBatch, code: str, message: str) -> None:
        if not self.connected:
            return
        with contextlib.suppress(ConnectionError):
            await self._send(
                lambda i: ErrorMsg(id=i, code=code, message=message[:2000], ref_id=b.id)
            )
