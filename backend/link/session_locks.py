"""Per-session locks of the console's transitions that wait for the robot (SQLite's phased
path, :func:`backend.link.dispatch.transition_phased`).

A transition holds its session's lock from reading the session to recording the change. The
robot answers in between and usually reports the matching state right after its ack (paused,
idle, ...); the link maps such reports onto the session (:mod:`backend.link.mapping`). Mapped
before the console's change is recorded, an ``idle`` that follows a therapist's stop would
read as "the robot finished the exercise" and the stop would then be refused; mapped after
the NEXT transition (a report of the start mapped after a pause), a stale ``running`` would
resume a paused session. So the link maps a report of a session while holding the same lock
(FIFO): each report is mapped after the transition it answers and before the next one, in
the order the row lock gave them when the transition was one transaction. One server
process (SQLite): in-process locks suffice. They are :class:`~backend.core.gate.Gate` permits,
which any event loop can wait on (the link's and a request's loop are not always the same,
e.g. under the test client).
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from backend.core.db import ADMISSION_TIMEOUT_S
from backend.core.gate import Gate

_locks: weakref.WeakValueDictionary[str, Gate] = weakref.WeakValueDictionary()
_mutex = threading.Lock()


def _gate(session_id: str) -> Gate:
    with _mutex:
        gate = _locks.get(session_id)
        if gate is None:
            gate = _locks[session_id] = Gate(1)
        return gate


@asynccontextmanager
async def holding(session_id: str | None) -> AsyncIterator[None]:
    """Hold ``session_id``'s lock (one transition or robot report of a session at a time; None:
    no lock); a :class:`~backend.core.gate.GateTimeout` after the admission timeout."""
    if session_id is None:
        yield
        return
    gate = _gate(session_id)  # kept alive by this frame while held or awaited
    await gate.acquire(ADMISSION_TIMEOUT_S)
    try:
        yield
    finally:
        gate.release()
