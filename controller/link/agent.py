"""The controller process's glue: the link on one side, the runtime on the other.

Threads: the CONTROL THREAD (:class:`~controller.link.control.ControlThread`) runs the fixed-rate
loop read -> estimate -> control -> safety -> write and nothing else; the ASYNCIO THREAD runs
the :class:`~controller.link.client.LinkClient`, this agent's handlers, the telemetry uplink
(:mod:`controller.link.uplink`) and a 100 Hz pump. They meet at the runtime's lock (commands;
an e-stop also raises the runtime's lock-free flag first), the telemetry ring (lock-free) and a
``queue.SimpleQueue`` of runtime events.

From the server:

- ``Job``: refused at once if its id was seen before (accepted or not), if it expired, or if the
  robot is not idle; otherwise PLANNED HERE from its trajectory spec
  (:func:`controller.link.jobs.runtime_job`) in a worker thread, and submitted to the runtime,
  which validates it again against the machine limits and the patient's envelope and refuses
  stale ids. Answer: ``Ack(ref_id)``, or ``ErrorMsg(rejected)`` with every reason plus an Event.
- ``Command``: ``estop`` is executed the moment it is read (before any queued job or command;
  never refused). The others run in order: ``arm``, ``start``, ``pause``, ``resume``, ``stop``,
  ``rearm`` map onto the state machine's transitions (``stop`` in Holding / EStopped is the
  state machine's ``reset``: back to Idle with the valves closed, the job dropped); a transition
  the state machine refuses is answered with ``ErrorMsg(rejected)`` naming the state and the
  reason, plus an Event; the arm stays where the state machine keeps it. Motion-enabling
  commands (arm, start, resume, rearm) are also refused when their command id was seen before,
  when they were issued more than ``command_max_age`` ago, or when they name another session
  than the loaded job's.
- The server's Heartbeats (every 50 ms by default) feed the runtime's watchdog
  (:meth:`Runtime.heartbeat`); 200 ms without one and the runtime performs its protective stop
  by itself (docs/safety.md), whatever the asyncio side is doing. Only an explicit ``rearm``
  leaves that stop.

To the server: ``StateMsg`` on every state change and every ``state_interval``; ``Event`` for
transitions, safety alarms (priority = the rule's severity), faults, refused jobs / commands and
rejected server messages (kept in a bounded outbox while the link is down); telemetry through
the uplink.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import threading
import time
from collections import deque
from collections.abc import Callable

from controller.link.client import Connection, LinkClient
from controller.link.config import LinkConfig
from controller.link.control import ControlThread
from controller.link.jobs import JobRejected, runtime_job
from controller.link.report import Reporter
from controller.link.telemetry import TelemetryRing, TruthSource
from controller.link.uplink import TelemetryUplink
from controller.model.params import RobotModel
from controller.model.patient import PatientProfile
from controller.protocol import (
    PROTOCOL_VERSION,
    Ack,
    Capabilities,
    Command,
    ErrorMsg,
    Hello,
    Job,
    Message,
    SpoolStatus,
)
from controller.runtime.loop import Runtime
from controller.runtime.spool import Spool
from controller.runtime.states import State

__all__ = ["Agent"]

log = logging.getLogger("pneumarm.controller.link")

_MOTION_COMMANDS = frozenset({"arm", "start", "resume", "rearm"})
_PUMP_PERIOD = 0.01
RESEND_WINDOW_S = 2.5
"""Events sent this long before a link loss are sent again on the next link: a link that died
without a close (a cut cable, a killed server) swallows what is written into it until the
silent-server timeout notices, and the events of a protective stop are written exactly then.
The server stores an identical event (session, kind, time, text) once."""


class Agent:
    """One robot's controller process (see the module docstring).

    ``runtime`` must not have a telemetry sink or event callback of its own: the agent installs
    its ring and its event queue. ``truth``: the hardware's true-angle source for the
    ``q_true_*`` channels (the twin's), or None. ``prepare``: builds a job's controller ahead of
    :meth:`Runtime.submit`, off the control thread (:class:`controller.link.jobs.ControllerCache`).
    """

    def __init__(
        self,
        runtime: Runtime,
        spool: Spool,
        config: LinkConfig,
        capabilities: Capabilities,
        *,
        truth: TruthSource | None = None,
        ring_capacity: int = 1 << 16,
        outbox: int = 1000,
        prepare: Callable[[str, RobotModel, PatientProfile | None], None] | None = None,
        stop_grace: float = 3.0,
    ) -> None:
        self.rt = runtime
        self.spool = spool
        self.config = config
        self.capabilities = capabilities
        self.prepare = prepare
        self.stop_grace = stop_grace
        self.ring = TelemetryRing(ring_capacity, truth)
        self.report = Reporter(runtime, self.ring, outbox)
        self._sent_recent: deque[tuple[float, Callable[[int], Message]]] = deque(maxlen=outbox)
        runtime.sink = self.ring
        runtime.on_event = self.report.on_runtime_event
        self.client = LinkClient(config, self)
        self.control = ControlThread(runtime, on_exit=self._control_exited)
        self.uplink = TelemetryUplink(
            self.ring,
            spool,
            self.client.next_id,
            max_batch_samples=config.max_batch_samples,
            resend_after=config.resend_after,
            alarm=lambda m: self.report.event("alarm", "medium", m),
        )
        self.rejected_inbound = 0
        self.last_estop_rx_ns = 0
        self.last_heartbeat: float | None = None  # runtime time of the last server heartbeat
        self.heartbeat_log: deque[float] = deque(maxlen=256)  # the recent ones (diagnostics)
        self._conn: Connection | None = None
        self._seen_jobs: deque[str] = deque(maxlen=10000)
        self._seen_jobs_set: set[str] = set()
        self._seen_cmds: deque[str] = deque(maxlen=10000)
        self._seen_cmds_set: set[str] = set()
        self._reported: State | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._stopping = threading.Event()
        self._work: asyncio.Queue[tuple[Connection, Job | Command]] | None = None

    # ------------------------------------------------------------------ lifecycle

    async def run(self) -> int:
        """Activate the hardware, start the control thread and the link; returns when
        :meth:`request_stop` is called (or the control loop ends): 0, or 3 if the loop crashed."""
        self._loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        self._work = asyncio.Queue()
        if self._stopping.is_set():
            self._stop.set()
        ack = self.rt.activate()
        if not ack.accepted:
            log.error("hardware did not activate: %s", ack.message)
        self.control.start()
        link_stop = asyncio.Event()
        tasks = [
            asyncio.create_task(self._pump(), name="pump"),
            asyncio.create_task(self._dispatcher(), name="dispatch"),
            asyncio.create_task(self.client.run(link_stop), name="link"),
        ]
        try:
            await self._stop.wait()
        finally:
            self.control.stop()  # the valves close first
            with contextlib.suppress(Exception):
                await self.uplink.spool_new()  # the last samples reach the spool
                await self._deliver(self.stop_grace)
            link_stop.set()
            for t in tasks[:2]:
                t.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(tasks[2], 5.0)
            for t in tasks:
                t.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await t
            self._log_totals()
        return 3 if self.control.crashed else 0

    async def _deliver(self, grace: float) -> None:
        """At exit: give a live link up to ``grace`` s to take the spool (the rest is replayed
        by the next run)."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + grace
        while self.client.status == "connected" and loop.time() < deadline:
            await self.uplink.apply_acks()
            if (await asyncio.to_thread(self.spool.stats)).batches == 0:
                return
            await asyncio.sleep(0.05)

    def _log_totals(self) -> None:
        for sid, n in sorted(self.ring.recorded().items()):
            log.info("telemetry of session %s: %d samples recorded", sid, n)
        st = self.spool.stats()
        log.info(
            "telemetry spool: %d samples in %d batches not yet acknowledged; ring overruns %d",
            st.samples, st.batches, self.ring.overruns,
        )  # fmt: skip

    def request_stop(self) -> None:
        """Stop the agent (thread-safe): the loop ends after its tick, valves closed."""
        self._stopping.set()
        loop, stop = self._loop, self._stop
        if loop is not None and stop is not None and not loop.is_closed():
            loop.call_soon_threadsafe(stop.set)

    def _control_exited(self, why: str) -> None:
        if self.control.crashed:
            self.report.event("fault", "high", why)
        self.request_stop()

    # ------------------------------------------------------------------ LinkHandler

    def hello(self, msg_id: int) -> Hello:
        spool = tuple(
            SpoolStatus(session_id=s, first_unacked_seq=a, last_seq=b)
            for s, a, b in self.spool.status()[:1000]
        )
        cfg = self.config
        return Hello(
            id=msg_id,
            protocol_version=PROTOCOL_VERSION,
            software_version=cfg.software_version,
            robot_id=cfg.robot_id,
            robot_config_version=cfg.robot_config_version or self.rt.model.config_version,
            capabilities=self.capabilities,
            spool=spool,
        )

    async def on_connected(self, conn: Connection) -> None:
        self._conn = conn
        limit = self.rt.config.safety.heartbeat_timeout
        every = conn.welcome.heartbeat_interval_s
        if limit is not None and 2.0 * every > limit:
            why = (
                f"the server sends heartbeats every {every:g} s: too slow for this controller's"
                f" {limit:g} s link watchdog (expect protective stops; fix the server's"
                " PNEUMARM_LINK_HEARTBEAT_INTERVAL_S)"
            )
            log.warning("%s", why)
            self.report.event("alarm", "medium", why)
        await self._send(conn, self.report.state_msg)
        self._reported = self.rt.state
        await self._flush()
        conn.spawn(self.uplink.run(conn))

    async def on_disconnected(self, reason: str) -> None:
        self._conn = None
        self.uplink.link_down()
        self._requeue_recent(time.monotonic())

    def _requeue_recent(self, now: float) -> None:
        """Put the events sent within :data:`RESEND_WINDOW_S` back at the head of the outbox,
        in their order (see RESEND_WINDOW_S)."""
        again = [b for ts, b in self._sent_recent if now - ts <= RESEND_WINDOW_S]
        self._sent_recent.clear()
        for build in reversed(again):
            self.report.outbox.appendleft(build)

    def on_heartbeat(self) -> None:
        t = self.rt.now()
        self.last_heartbeat = t
        self.heartbeat_log.append(t)
        self.rt.heartbeat(t)

    def on_rejected(self, code: str, message: str) -> None:
        self.rejected_inbound += 1
        log.warning("rejected a message from the server (%s): %s", code, message)
        self.report.event("alarm", "low", f"rejected a message from the server ({code}): {message}")

    async def on_message(self, conn: Connection, msg: Message, rx_ns: int) -> None:
        if isinstance(msg, Command) and msg.type == "estop":
            await self._estop(conn, msg, rx_ns)
        elif isinstance(msg, Job | Command):
            assert self._work is not None
            self._work.put_nowait((conn, msg))
        elif isinstance(msg, Ack):
            self.uplink.on_ack(msg, asyncio.get_running_loop().time())
        elif isinstance(msg, ErrorMsg):
            if not self.uplink.on_error(msg):
                log.warning("server error (%s): %s", msg.code, msg.message)
        else:
            await self.client.reject(
                conn, "rejected", f"{msg.type} messages go to the server, not to robots", msg.id
            )

    # ------------------------------------------------------------------ commands and jobs

    async def _estop(self, conn: Connection, msg: Command, rx_ns: int) -> None:
        self.last_estop_rx_ns = rx_ns
        ack = self.rt.command("estop", f"e-stop from the console (command {msg.command_id})")
        self._remember(self._seen_cmds, self._seen_cmds_set, msg.command_id)
        log.warning("e-stop received: %s", ack.state.value)
        await self._ack(conn, msg)

    async def _ack(self, conn: Connection, msg: Job | Command) -> None:
        await self._send(conn, lambda i: Ack(id=i, ref_id=msg.id, session_id=msg.session_id))

    async def _dispatcher(self) -> None:
        assert self._work is not None
        while True:
            conn, msg = await self._work.get()
            try:
                if isinstance(msg, Job):
                    await self._job(conn, msg)
                else:
                    await self._command(conn, msg)
            except Exception as exc:  # a bug here must not end the dispatcher
                log.exception("handling %s failed", msg.type)
                await self._refuse(conn, msg.id, f"internal error: {type(exc).__name__}", None)

    def _command_refusal(self, msg: Command) -> str | None:
        name = msg.type
        if name not in _MOTION_COMMANDS:
            return None
        if msg.command_id in self._seen_cmds_set:
            return f"replayed command id {msg.command_id!r}: {name} refused"
        age = time.time() - msg.issued_at
        if not math.isfinite(age) or abs(age) > self.config.command_max_age:
            return (
                f"stale {name}: issued {age:.1f} s ago (limit {self.config.command_max_age:g} s;"
                " check the clocks of the robot PC and the server)"
            )
        loaded = self.report.loaded_session()
        if msg.session_id is not None and loaded is not None and msg.session_id != loaded:
            return f"{name} names session {msg.session_id}, but the loaded job is of {loaded}"
        return None

    async def _command(self, conn: Connection, msg: Command) -> None:
        why = self._command_refusal(msg)
        self._remember(self._seen_cmds, self._seen_cmds_set, msg.command_id)
        sid = msg.session_id or self.report.loaded_session()
        if why is None:
            name: str = msg.type
            if name == "stop" and self.rt.state in (State.HOLDING, State.ESTOPPED):
                name = "reset"
            ack = self.rt.command(name, f"{msg.type} from the console")
            if ack.accepted:
                await self._ack(conn, msg)
                return
            why = f"{msg.type} refused in state {ack.state.value}: {ack.message}"
        await self._refuse(conn, msg.id, why, sid)

    async def _job(self, conn: Connection, msg: Job) -> None:
        reasons: list[str] = []
        if msg.job_id in self._seen_jobs_set:
            reasons.append(f"duplicate job id {msg.job_id!r} (already received)")
        self._remember(self._seen_jobs, self._seen_jobs_set, msg.job_id)
        now = time.time()
        if msg.expires_at < msg.issued_at:
            reasons.append("expires_at is before issued_at")
        elif now > msg.expires_at:
            reasons.append(f"job expired {now - msg.expires_at:.1f} s ago")
        st = self.rt.state
        if st is not State.IDLE:
            reasons.append(f"jobs are accepted only in idle, not {st.value}")
        prepared = None
        if not reasons:
            issued = self.rt.now() - (now - msg.issued_at)
            try:
                prepared = await asyncio.to_thread(
                    runtime_job, msg, self.rt.model, issued_at=issued
                )
            except JobRejected as exc:
                reasons += exc.reasons
            except Exception as exc:  # the planner is big: report, never crash
                reasons.append(f"planning failed: {type(exc).__name__}: {exc}")
        text = f"job {msg.job_id!r} rejected: " + "; ".join(reasons)
        if prepared is not None:
            if self.prepare is not None:
                j = prepared.job
                with contextlib.suppress(Exception):  # submit() reports an unusable controller
                    await asyncio.to_thread(self.prepare, j.controller, self.rt.model, j.profile)
            ack = await asyncio.to_thread(self.rt.submit, prepared.job)
            if ack.accepted:
                first = await asyncio.to_thread(self._first_seq, msg.session_id)
                self.report.job_sessions[msg.job_id] = msg.session_id
                self.ring.expect(msg.job_id, msg.session_id, first)
                await self._ack(conn, msg)
                for note in prepared.notes[:5]:
                    self.report.event("note", "info", f"job {msg.job_id!r}: {note}", msg.session_id)
                return
            text = ack.message
        await self._refuse(conn, msg.id, text, msg.session_id)

    def _first_seq(self, session_id: str) -> int:
        """Where a session's numbering continues (a restarted controller resumes after the
        spool's high-water mark, never re-using a sequence number the server may hold)."""
        return self.spool.last_seq(session_id) + 1

    async def _refuse(self, conn: Connection, ref: int, why: str, sid: str | None) -> None:
        log.warning("%s", why)
        self.report.event("note", "medium", why, sid)
        await self._send(
            conn,
            lambda i: ErrorMsg(id=i, code="rejected", message=why[:2000], ref_id=ref),
        )

    @staticmethod
    def _remember(order: deque[str], seen: set[str], key: str) -> None:
        if key in seen:
            return
        if len(order) == order.maxlen:
            seen.discard(order[0])
        order.append(key)
        seen.add(key)

    async def _send(self, conn: Connection | None, build: Callable[[int], Message]) -> bool:
        if conn is None or conn.closed:
            return False
        try:
            await conn.send(build)
        except ConnectionError:
            return False
        return True

    async def _flush(self) -> None:
        conn = self._conn
        while self.report.outbox and conn is not None and not conn.closed:
            build = self.report.outbox.popleft()
            if not await self._send(conn, build):
                self.report.outbox.appendleft(build)
                return
            self._sent_recent.append((time.monotonic(), build))

    async def _pump(self) -> None:
        """100 Hz: runtime events, state reports, telemetry batches, acks."""
        loop = asyncio.get_running_loop()
        cfg = self.config
        next_batch = next_state = loop.time()
        while True:
            await asyncio.sleep(_PUMP_PERIOD)
            self.report.drain_runtime_events()
            now = loop.time()
            st = self.rt.state
            if st is not self._reported or now >= next_state:
                if await self._send(self._conn, self.report.state_msg):
                    self._reported = st
                next_state = now + cfg.state_interval
            await self._flush()
            if now >= next_batch:
                next_batch = max(next_batch + cfg.batch_interval, now)
                await self.uplink.spool_new()
                await self.uplink.apply_acks()
