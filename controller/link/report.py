"""What the controller tells the console besides telemetry: ``StateMsg`` and ``Event``.

:class:`Reporter` turns the runtime's events (transitions, safety alarms) into protocol
Events with IEC 60601-1-8 priorities, keeps them in a bounded outbox while the link is down
(the oldest are dropped first and counted), and builds the StateMsg of the moment: the state,
the loaded job and its session, the estimated angles and the alarms in force (the active rules,
plus what caused the stop while the robot is stopped).

Thread use: :meth:`Reporter.on_runtime_event` is the runtime's callback and may run in the
control thread: it only puts a tuple on a ``queue.SimpleQueue``. Everything else runs on the
asyncio side.
"""

from __future__ import annotations

import math
import queue
from collections import deque
from collections.abc import Callable
from typing import Any

from controller.link.telemetry import TelemetryRing
from controller.protocol import Event, Message, StateMsg
from controller.runtime.config import RuntimeEvent
from controller.runtime.loop import Runtime
from controller.runtime.states import STOP_STATES, State

__all__ = ["Reporter"]

_LIMIT_RULES = frozenset({"machine_limit", "patient_rom"})
_PRIORITIES = ("high", "medium", "low")


class Reporter:
    """States and events for the console (see the module docstring)."""

    def __init__(self, runtime: Runtime, ring: TelemetryRing, outbox: int = 1000) -> None:
        self.rt = runtime
        self.ring = ring
        self.outbox: deque[Callable[[int], Message]] = deque(maxlen=outbox)
        self.dropped = 0
        self.job_sessions: dict[str, str] = {}  # job id -> the console's session id
        self._queue: queue.SimpleQueue[tuple[RuntimeEvent, tuple[str, ...]]] = queue.SimpleQueue()
        self._stop_cause: tuple[str, ...] = ()

    def loaded_session(self) -> str | None:
        """The session of the job the runtime holds, or None."""
        vj = self.rt.job
        return None if vj is None else self.job_sessions.get(vj.job_id)

    def on_runtime_event(self, ev: RuntimeEvent) -> None:
        """The runtime's callback (control thread or a command's thread): never blocks."""
        rules: tuple[str, ...] = ()
        if ev.kind == "transition" and ev.state is State.HOLDING:
            rules = tuple(b.rule for b in self.rt.supervisor.stopping())
        self._queue.put((ev, rules))

    def drain_runtime_events(self) -> None:
        """Runtime events -> Events in the outbox (asyncio side)."""
        while True:
            try:
                ev, rules = self._queue.get_nowait()
            except queue.Empty:
                return
            sid = self.loaded_session() or self.ring.recording
            if ev.kind == "alarm":
                kind = "limit_hit" if ev.rule in _LIMIT_RULES else "alarm"
                prio = ev.severity if ev.severity in _PRIORITIES else "medium"
                self.event(kind, prio, ev.message, sid, {"rule": ev.rule, "state": ev.state.value})
            elif ev.kind == "transition":
                st = ev.state
                if st is State.HOLDING:
                    self._stop_cause = rules or ("protective_stop",)
                elif st is State.ESTOPPED:
                    self._stop_cause = ("estop",)
                elif st is State.FAULT:
                    self._stop_cause = ("fault",)
                    self.event("fault", "high", ev.message, sid)
                elif st not in STOP_STATES:
                    self._stop_cause = ()
                prio = "high" if st in STOP_STATES else "info"
                self.event("state_change", prio, ev.message, sid, {"state": st.value})

    def event(
        self,
        kind: str,
        priority: str,
        message: str,
        session_id: str | None = None,
        data: dict[str, Any] | None = None,
    ) -> None:
        """Queue an Event (its id is given when it is sent). Safe from any thread."""
        if len(self.outbox) == self.outbox.maxlen:
            self.dropped += 1
        body = {"session_id": session_id, "kind": kind, "priority": priority,
                "message": message[:1000], "t": self.rt.t, "data": data or {}}  # fmt: skip
        self.outbox.append(lambda i: Event.model_validate({"id": i, **body}))

    def state_msg(self, msg_id: int) -> StateMsg:
        """The StateMsg of this moment."""
        rt = self.rt
        vj = rt.job
        job_id = None if vj is None else vj.job_id
        sid = None if job_id is None else self.job_sessions.get(job_id)
        alarms = {b.rule for b in rt.supervisor.breaches}
        if rt.state in STOP_STATES:
            alarms.update(self._stop_cause)
        q0, q1 = (float(x) for x in rt.estimator.q)
        q = (q0, q1) if math.isfinite(q0) and math.isfinite(q1) else None
        return StateMsg(
            id=msg_id,
            state=rt.state.value,
            session_id=sid,
            job_id=job_id,
            t=self.ring.session_time(rt.t),
            alarms=tuple(sorted(alarms))[:64],
            q=q,
        )
