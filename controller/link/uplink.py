"""Telemetry uplink: ring -> batches -> durable spool -> server, and acknowledgements back.

The order that makes telemetry loss-free (ARCHITECTURE.md, issue 5):

1. every ``batch_interval`` the rows the control thread left in the
   :class:`~controller.link.telemetry.TelemetryRing` become ``TelemetryBatch`` messages, are
   encoded, and are COMMITTED to the :class:`~controller.runtime.spool.Spool` (SQLite WAL,
   synchronous=FULL) before anything is sent;
2. while a link is up, each spooled batch is then sent (byte for byte what is in the spool);
3. an ``Ack(session_id, through_seq)`` from the server (sent only after its database commit)
   deletes the spooled batches up to ``through_seq``, capped at the highest sequence number
   actually sent on this link (an ack for data never sent deletes nothing);
4. after every (re)connect: everything unacknowledged is replayed from the spool in order,
   page by page, then live batches follow (a batch already replayed is not sent twice);
5. if acknowledgements stop advancing for ``resend_after`` while sent data is unacknowledged
   (a lost ack, a failed server commit), the unacknowledged part is sent again: the server's
   store is idempotent by (session, seq).

A session whose batches the server refuses outright (``ErrorMsg`` rejected / malformed /
oversized naming one of our batch ids) is no longer sent on this run (resending it would only
exhaust the server's error budget); its data stays in the spool, and the refusal is reported.

All spool calls run in worker threads: the event loop never waits on a disk flush.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Callable
from dataclasses import dataclass

import msgpack

from controller.link.client import Connection
from controller.link.telemetry import TelemetryRing, make_batches
from controller.protocol import Ack, ErrorMsg, encode, upgrade_spooled
from controller.runtime.spool import Spool, SpoolError

__all__ = ["TelemetryUplink", "UplinkStats"]

log = logging.getLogger("pneumarm.controller.link")

_PAGE = 64  # batches per spool read during a replay


@dataclass
class UplinkStats:
    """Counters (batches unless named): spooled, sent (live), replayed, acked samples."""

    spooled: int = 0
    spooled_samples: int = 0
    sent: int = 0
    replayed: int = 0
    resent: int = 0
    acked_samples: int = 0
    spool_errors: int = 0
    refused_sessions: int = 0


@dataclass(frozen=True, slots=True)
class _Item:
    session_id: str
    seq_start: int
    n: int
    batch_id: int
    payload: bytes

    @property
    def end(self) -> int:
        return self.seq_start + self.n - 1


def _payload_id(payload: bytes) -> int | None:
    try:
        obj = msgpack.unpackb(payload, raw=False)
        return int(obj["id"])
    except Exception:  # a corrupt spool row: it is still sent, only not matched to errors
        return None


class TelemetryUplink:
    """See the module docstring. ``alarm(message)`` reports a problem to the console."""

    def __init__(
        self,
        ring: TelemetryRing,
        spool: Spool,
        next_id: Callable[[], int],
        *,
        max_batch_samples: int = 1000,
        resend_after: float = 5.0,
        alarm: Callable[[str], None] | None = None,
    ) -> None:
        self.ring = ring
        self.spool = spool
        self.next_id = next_id
        self.max_batch_samples = max_batch_samples
        self.resend_after = resend_after
        self.alarm = alarm or (lambda m: None)
        self.stats = UplinkStats()
        self.refused: set[str] = set()
        self._fresh: asyncio.Queue[_Item] = asyncio.Queue()
        self._live = False
        self._sent_max: dict[str, int] = {}  # highest seq sent on the current link
        self._acked: dict[str, int] = {}  # highest seq acknowledged (to apply to the spool)
        self._applied: dict[str, int] = {}  # highest seq applied to the spool
        self._inflight: dict[int, str] = {}  # batch id -> session (this link)
        self._progress = 0.0  # loop time of the last ack progress

    # ------------------------------------------------------------------ spooling (always)

    async def spool_new(self) -> int:
        """Drain the ring into the spool (and the live queue); returns the samples spooled."""
        segments = self.ring.drain()
        if not segments:
            return 0
        items = []
        for b in make_batches(segments, self.next_id, self.max_batch_samples):
            items.append(_Item(b.session_id, b.seq_start, b.n, b.id, encode(b)))
        try:
            await asyncio.to_thread(self._append, items)
        except SpoolError as exc:
            self.stats.spool_errors += 1
            log.error("%s", exc)
            self.alarm(f"telemetry spool not writable ({exc}): samples are sent without a copy")
        n = sum(it.n for it in items)
        self.stats.spooled += len(items)
        self.stats.spooled_samples += n
        if self._live:
            for it in items:
                self._fresh.put_nowait(it)
        return n

    def _append(self, items: list[_Item]) -> None:
        for it in items:
            self.spool.append(it.session_id, it.seq_start, it.n, it.payload)

    # ------------------------------------------------------------------ acknowledgements

    def on_ack(self, msg: Ack, loop_time: float) -> None:
        """An Ack from the server (only telemetry acks carry session_id + through_seq)."""
        self._inflight.pop(msg.ref_id, None)
        sid, through = msg.session_id, msg.through_seq
        if sid is None or through is None:
            return
        through = min(through, self._sent_max.get(sid, -1))
        if through > self._acked.get(sid, -1):
            self._acked[sid] = through
            self._progress = loop_time

    def on_error(self, msg: ErrorMsg) -> bool:
        """An ErrorMsg from the server; True if it was about one of our batches."""
        sid = self._inflight.pop(msg.ref_id, None) if msg.ref_id is not None else None
        if sid is None:
            return False
        if msg.code in ("rejected", "malformed", "oversized") and sid not in self.refused:
            self.refused.add(sid)
            self.stats.refused_sessions += 1
            self.alarm(
                f"the server refused telemetry of session {sid} ({msg.code}: {msg.message});"
                " it is kept in the spool and not sent again by this run"
            )
        return True

    async def apply_acks(self) -> None:
        """Delete acknowledged batches from the spool (coalesced, in a worker thread)."""
        todo = [(s, t) for s, t in self._acked.items() if t > self._applied.get(s, -1)]
        for sid, through in todo:
            before = self._applied.get(sid, -1)
            try:
                await asyncio.to_thread(self.spool.ack, sid, through)
            except SpoolError as exc:
                log.error("%s", exc)
                return
            self._applied[sid] = through
            if before >= 0:
                self.stats.acked_samples += through - before
            else:
                self.stats.acked_samples += through + 1

    # ------------------------------------------------------------------ the link's side

    def link_down(self) -> None:
        self._live = False
        self._inflight.clear()

    async def run(self, conn: Connection) -> None:
        """Per link: replay the spool, then send live batches; resend on a stalled ack."""
        loop = asyncio.get_running_loop()
        self._sent_max = {}
        self._acked = {}
        self._inflight.clear()
        while not self._fresh.empty():  # everything queued is also in the spool
            self._fresh.get_nowait()
        self._live = True
        self._progress = loop.time()
        await self._replay(conn, None)
        while True:
            item: _Item | None = None
            with contextlib.suppress(TimeoutError):
                item = await asyncio.wait_for(self._fresh.get(), self.resend_after / 2)
            if (
                item is not None
                and item.session_id not in self.refused
                and item.end > self._sent_max.get(item.session_id, -1)
            ):
                await self._send(
                    conn, item.session_id, item.seq_start, item.n, item.payload, item.batch_id
                )
                self.stats.sent += 1
            if loop.time() - self._progress > self.resend_after:
                pending = {
                    s: m
                    for s, m in self._sent_max.items()
                    if m > self._applied.get(s, -1) and m > self._acked.get(s, -1)
                    and s not in self.refused
                }  # fmt: skip
                self._progress = loop.time()
                if pending:
                    log.info("telemetry acks stalled; resending %d session(s)", len(pending))
                    self.stats.resent += await self._replay(conn, pending)

    async def _send(
        self, conn: Connection, sid: str, seq_start: int, n: int, payload: bytes, bid: int | None
    ) -> None:
        if bid is not None:
            if len(self._inflight) > 100_000:
                self._inflight.clear()
            self._inflight[bid] = sid
        await conn.send_bytes(payload)
        end = seq_start + n - 1
        if end > self._sent_max.get(sid, -1):
            self._sent_max[sid] = end

    def _page(self, sid: str, after: int) -> list[tuple[str, int, int, bytes]]:
        # frames spooled by an older controller (protocol v1) are sent in today's format
        return [
            (s, a, n, upgrade_spooled(p))
            for s, a, n, p in self.spool.pending(sid, after=after, limit=_PAGE)
        ]

    async def _replay(self, conn: Connection, upto: dict[str, int] | None) -> int:
        """Send the spool's unacknowledged batches (``upto``: only these sessions, up to that
        seq), in order. Returns the batches sent."""
        sent = 0
        status = await asyncio.to_thread(self.spool.status)
        for sid, first, _last in status:
            if sid in self.refused or (upto is not None and sid not in upto):
                continue
            limit = None if upto is None else upto[sid]
            after = first - 1
            while True:
                rows = await asyncio.to_thread(self._page, sid, after)
                if not rows:
                    break
                for _s, seq_start, n, payload in rows:
                    if limit is not None and seq_start > limit:
                        rows = []
                        break
                    await self._send(conn, sid, seq_start, n, payload, _payload_id(payload))
                    after = seq_start
                    sent += 1
                if not rows:
                    break
        if upto is None:
            self.stats.replayed += sent
        return sent
