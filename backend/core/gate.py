"""A counting semaphore that event loops *and* threads can wait on (FIFO, thread-safe).

Waiting coroutines hold no worker thread and no executor thread (a release hands the permit
to the next waiter through its loop's ``call_soon_threadsafe``), so queueing requests can never
starve the permit holders of the threads they need to finish. Works across event loops (each
TestClient request runs its own).

Three classes of waiters: ``acquire(bulk=True)`` (the robots' telemetry ingest: many, each a
few ms, latency-tolerant because the robot keeps what is not acknowledged) queues behind the
ordinary waiters (requests, the links' state writes: a person or a robot is waiting). A release
serves the ordinary queue first, but after :data:`BULK_EVERY` ordinary grants in a row with
bulk waiters queued it serves one bulk waiter, so neither class can starve the other.
``acquire_blocking(first=True)`` (the group commit of the reads' audit entries: one thread, a
commit of about a millisecond that every waiting read's answer needs) is served before both:
it waits only for the holder. It cannot starve the others: it holds the turn for one short
commit, then gathers its next batch without waiting in the queue.
"""

from __future__ import annotations

import asyncio
import threading
from collections import deque
from typing import Any


class GateTimeout(TimeoutError):
    """The permit did not come within the timeout."""


BULK_EVERY = 4  # ordinary grants in a row before a waiting bulk waiter gets its turn


class Gate:
    def __init__(self, permits: int) -> None:
        if permits < 1:
            raise ValueError(f"permits must be >= 1, got {permits}")
        self._free = permits
        self._lock = threading.Lock()
        self._waiters: deque[Any] = deque()  # (loop, future) or threading.Event
        self._first: deque[threading.Event] = deque()  # served before everyone (see above)
        self._bulk: deque[Any] = deque()  # the same, for bulk waiters
        self._streak = 0  # ordinary grants in a row while bulk waiters waited

    async def acquire(self, timeout: float, *, bulk: bool = False) -> None:
        loop = asyncio.get_running_loop()
        queue = self._bulk if bulk else self._waiters
        with self._lock:
            if self._free > 0 and not self._waiters and not self._bulk and not self._first:
                self._free -= 1
                return
            fut: asyncio.Future[None] = loop.create_future()
            entry = (loop, fut)
            queue.append(entry)
        try:
            await asyncio.wait_for(asyncio.shield(fut), timeout)
        except BaseException as exc:  # timeout or cancellation
            with self._lock:
                granted = entry not in queue
                if not granted:
                    queue.remove(entry)
            if granted:  # the permit arrived meanwhile: pass it on
                self.release()
            if isinstance(exc, asyncio.TimeoutError):
                raise GateTimeout(f"no permit within {timeout} s") from None
            raise

    def acquire_blocking(self, timeout: float, *, first: bool = False) -> None:
        """The same from a thread (blocks it); ``first``: served before every other waiter."""
        queue = self._first if first else self._waiters
        with self._lock:
            if self._free > 0 and not self._waiters and not self._bulk and not self._first:
                self._free -= 1
                return
            event = threading.Event()
            queue.append(event)
        if event.wait(timeout):
            return
        with self._lock:
            granted = event not in queue
            if not granted:
                queue.remove(event)
        if granted:
            self.release()
        raise GateTimeout(f"no permit within {timeout} s")

    def release(self) -> None:
        with self._lock:
            if self._first:
                self._first.popleft().set()
                return
            while self._waiters or self._bulk:
                if self._bulk and (not self._waiters or self._streak >= BULK_EVERY):
                    entry = self._bulk.popleft()
                    self._streak = 0
                else:
                    entry = self._waiters.popleft()
                    self._streak = self._streak + 1 if self._bulk else 0
                if isinstance(entry, threading.Event):
                    entry.set()
                    return
                loop, fut = entry
                try:
                    loop.call_soon_threadsafe(_grant, fut)
                    return
                except RuntimeError:  # that loop is closed: its waiter is gone
                    continue
            self._free += 1


def _grant(fut: asyncio.Future[None]) -> None:
    if not fut.done():
        fut.set_result(None)
