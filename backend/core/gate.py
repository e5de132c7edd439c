"""A counting semaphore that event loops *and* threads can wait on (FIFO, thread-safe).

Waiting coroutines hold no worker thread and no executor thread (a release hands the permit
to the next waiter through its loop's ``call_soon_threadsafe``), so queueing requests can never
starve the permit holders of the threads they need to finish. Works across event loops (each
TestClient request runs its own).
"""

from __future__ import annotations

import asyncio
import threading
from collections import deque
from typing import Any


class GateTimeout(TimeoutError):
    """The permit did not come within the timeout."""


class Gate:
    def __init__(self, permits: int) -> None:
        if permits < 1:
            raise ValueError(f"permits must be >= 1, got {permits}")
        self._free = permits
        self._lock = threading.Lock()
        self._waiters: deque[Any] = deque()  # (loop, future) or threading.Event

    async def acquire(self, timeout: float) -> None:
        loop = asyncio.get_running_loop()
        with self._lock:
            if self._free > 0 and not self._waiters:
                self._free -= 1
                return
            fut: asyncio.Future[None] = loop.create_future()
            entry = (loop, fut)
            self._waiters.append(entry)
        try:
            await asyncio.wait_for(asyncio.shield(fut), timeout)
        except BaseException as exc:  # timeout or cancellation
            with self._lock:
                granted = entry not in self._waiters
                if not granted:
                    self._waiters.remove(entry)
            if granted:  # the permit arrived meanwhile: pass it on
                self.release()
            if isinstance(exc, asyncio.TimeoutError):
                raise GateTimeout(f"no permit within {timeout} s") from None
            raise

    def acquire_blocking(self, timeout: float) -> None:
        """The same from a thread (blocks it)."""
        with self._lock:
            if self._free > 0 and not self._waiters:
                self._free -= 1
                return
            event = threading.Event()
            self._waiters.append(event)
        if event.wait(timeout):
            return
        with self._lock:
            granted = event not in self._waiters
            if not granted:
                self._waiters.remove(event)
        if granted:
            self.release()
        raise GateTimeout(f"no permit within {timeout} s")

    def release(self) -> None:
        with self._lock:
            while self._waiters:
                entry = self._waiters.popleft()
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
