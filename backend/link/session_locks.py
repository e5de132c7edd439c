"""Per-session locks of the console's transitions that wait for the robot (SQLite's phased
path, :func:`backend.link.dispatch.transition_phased`).

A transition holds its session's lock from reading the session to recording the change. The
robot answers in between and usually reports the matching state right after its ack (paused,
idle, ...); the link maps such reports onto the session (:mod:`backend.link.mapping`). Mapped
before the console's change is recorded, an ``idle`` that follows a therapist's stop would
read as "the robot finished the exercise" and the stop would then be refused. So the link
waits for the lock (:func:`settled`) before it maps a state of that session: the robot's
reports are mapped after the console's change, in the order the row lock gave them when the
transition was one transaction. One server process (SQLite): in-process locks suffice. They are
:class:`~backend.core.gate.Gate` permits, which any event loop can wait on (the link's and a
request's loop are not always the same, e.g. under the test client).
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from backend.core.db import ADMISSION_TIMEOUT_S
from backend.core.gate import Gate

_locks: weakref.WeakValueDictionary[str, Gate] = weakref.WeakValueDictionary()
_held: dict[str, int] = {}  # holders and waiters per session (the gate lives while > 0)
_mutex = threading.Lock()


def _gate(session_id: str) -> Gate:
    with _mutex:
        gate = _locks.get(session_id)
        if gate is None:
            gate = _locks[session_id] = Gate(1)
        return gate


@asynccontextmanager
async def holding(session_id: str) -> AsyncIterator[None]:
    """Hold ``session_id``'s transition lock (one transition of a session at a time); a
    :class:`~backend.core.gate.GateTimeout` after the admission timeout."""
    gate = _gate(session_id)
    with _mutex:
        _held[session_id] = _held.get(session_id, 0) + 1
    try:
        await gate.acquire(ADMISSION_TIMEOUT_S)
        try:
            yield
        finally:
            gate.release()
    finally:
        with _mutex:
            n = _held.pop(session_id, 1) - 1
            if n > 0:
                _held[session_id] = n


async def settled(session_id: str | None) -> None:
    """Return once no transition of ``session_id`` is in flight (at once when none is)."""
    if session_id is None:
        return
    with _mutex:
        busy = _held.get(session_id, 0) > 0
        gate = _locks.get(session_id) if busy else None
    if gate is not None:
        await gate.acquire(ADMISSION_TIMEOUT_S)
        gate.release()
