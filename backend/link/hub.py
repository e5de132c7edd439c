"""Robot connections held by this process (:class:`Hub`) and the per-app :class:`LinkService`.

A :class:`RobotConnection` owns one controller's WebSocket: it numbers the server's messages
(strictly increasing ids), serialises sends, and matches the robot's ``Ack`` / ``ErrorMsg``
answers (by ``ref_id``) to the command that is waiting for them. :meth:`RobotConnection.handle`
is the bus handler: it runs the server-side sequence of an operator action (job, arm, start, ...)
against the robot's last reported state and answers ``{"status": "acked" | "rejected" |
"timeout" | "not_delivered", ...}``.

:func:`get_link` returns the app's :class:`LinkService` (created on first use, so an app that
never sees a robot costs nothing; the router's lifespan starts and closes it in a server).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, TypeVar

import anyio
from starlette.websockets import WebSocket, WebSocketState

from backend.core.db import Database
from backend.link.config import LinkSettings
from backend.live.bus import LiveBus, make_bus
from controller.protocol import Ack, Command, ErrorMsg, Job, Message, encode

__all__ = ["Hub", "LinkService", "RobotConnection", "get_link"]

log = logging.getLogger("pneumarm.link")
T = TypeVar("T")

# Robot runtime states (controller.runtime.states.State values; the backend may not import it).
IDLE, ARMED, RUNNING, PAUSED = "idle", "armed", "running", "paused"
HOLDING, ESTOPPED, FAULT = "holding", "estopped", "fault"


_BACKGROUND: set[asyncio.Future[None]] = set()


@dataclass(eq=False)
class RobotConnection:
    """One controller link (lives on the loop of its WebSocket)."""

    ws: WebSocket
    robot_id: uuid.UUID
    clinic_id: uuid.UUID
    serial: str
    settings: LinkSettings
    conn_id: str = field(default_factory=lambda: uuid.uuid4().hex[:12])
    state: str | None = None  # last StateMsg.state
    session_id: str | None = None  # last StateMsg.session_id
    job_id: str | None = None
    jobs: dict[str, str] = field(default_factory=dict)  # session id -> job id acked
    last_rx: float = field(default_factory=time.monotonic)
    closed: bool = False
    close_code: int | None = None
    close_reason: str = ""
    replaced: bool = False

    def __post_init__(self) -> None:
        # Server message ids: strictly increasing across reconnects too (microsecond clock).
        self._ids = itertools.count(time.time_ns() // 1000)
        self._send_lock = asyncio.Lock()
        self._pending: dict[int, asyncio.Future[Message]] = {}
        self.loop = asyncio.get_running_loop()

    @property
    def key(self) -> str:
        return str(self.robot_id)

    @property
    def send_lock(self) -> asyncio.Lock:
        """Held while a frame is written (:meth:`send`); the handshake holds it to send the
        Welcome before any command."""
        return self._send_lock

    def next_id(self) -> int:
        return next(self._ids)

    async def send(self, msg: Message) -> None:
        """Send one message (binary frame). Raises ConnectionError once the link is closed."""
        if self.closed:
            raise ConnectionError("link closed")
        data = encode(msg)
        async with self._send_lock:
            if self.closed or self.ws.client_state != WebSocketState.CONNECTED:
                raise ConnectionError("link closed")
            try:
                await self.ws.send_bytes(data)
            except Exception as exc:  # the socket went away under us
                self.closed = True
                raise ConnectionError(f"send failed: {type(exc).__name__}") from None

    async def call(self, build: Callable[[int], Message], timeout: float) -> Message:
        """Send ``build(id)`` and wait for the robot's Ack or ErrorMsg naming that id."""
        msg_id = self.next_id()
        fut: asyncio.Future[Message] = self.loop.create_future()
        self._pending[msg_id] = fut
        try:
            await self.send(build(msg_id))
            return await asyncio.wait_for(fut, timeout)
        finally:
            self._pending.pop(msg_id, None)

    def resolve(self, msg: Ack | ErrorMsg) -> bool:
        """Hand an answer to the waiting :meth:`call`; False if nobody waits for it."""
        ref = msg.ref_id
        fut = self._pending.get(ref) if ref is not None else None
        if fut is None or fut.done():
            return False
        fut.set_result(msg)
        return True

    def fail_pending(self) -> None:
        for fut in self._pending.values():
            if not fut.done():
                fut.set_exception(ConnectionError("link closed"))
        self._pending.clear()

    async def close(self, code: int, reason: str) -> None:
        """Close the WebSocket with ``code`` and ``reason`` (idempotent)."""
        if self.close_code is None:
            self.close_code, self.close_reason = code, reason
        self.closed = True
        self.fail_pending()
        with contextlib.suppress(Exception):
            if self.ws.client_state == WebSocketState.CONNECTED:
                await self.ws.close(code=code, reason=reason[:120])

    def close_soon(self, code: int, reason: str) -> None:
        """Schedule :meth:`close` on this link's loop (safe from any thread)."""

        def _go() -> None:
            task = asyncio.ensure_future(self.close(code, reason))
            _BACKGROUND.add(task)
            task.add_done_callback(_BACKGROUND.discard)

        try:
            running: asyncio.AbstractEventLoop | None = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is self.loop:
            _go()
        elif not self.loop.is_closed():
            self.loop.call_soon_threadsafe(_go)

    # --- commands from the console (the bus handler) ----------------------------------------

    async def _command(self, kind: str, session_id: str | None) -> dict[str, Any]:
        return await self._exchange(
            lambda i: Command(
                id=i,
                type=kind,
                command_id=uuid.uuid4().hex,
                session_id=session_id,
                issued_at=time.time(),
            ),
            kind,
        )

    async def _job(self, job: dict[str, Any]) -> dict[str, Any]:
        now = time.time()
        body = {**job, "issued_at": now, "expires_at": now + 300.0}

        def build(i: int) -> Message:
            return Job.model_validate({**body, "id": i})

        out = await self._exchange(build, "job")
        if out["status"] == "acked":
            self.jobs[str(job["session_id"])] = str(job["job_id"])
        return out

    async def _exchange(self, build: Callable[[int], Message], what: str) -> dict[str, Any]:
        t0 = time.perf_counter()
        try:
            answer = await self.call(build, self.settings.command_timeout_s)
        except TimeoutError:
            return {"status": "timeout", "detail": f"the robot did not answer the {what}"}
        except ConnectionError as exc:
            return {"status": "not_delivered", "detail": str(exc)}
        ms = (time.perf_counter() - t0) * 1e3
        if isinstance(answer, ErrorMsg):
            return {"status": "rejected", "detail": f"{what}: {answer.message}", "ms": ms}
        return {"status": "acked", "ms": ms}

    async def handle(self, body: dict[str, Any]) -> dict[str, Any]:
        """Run an operator action (see :mod:`backend.link.dispatch` for ``body``)."""
        op = str(body.get("op", ""))
        if self.closed:
            return {"status": "not_delivered", "detail": "link closed"}
        if op == "status":
            return {"status": "acked", "state": self.state, "session_id": self.session_id}
        if op != "action":
            return {"status": "rejected", "detail": f"unknown op {op!r}"}
        action = str(body.get("action"))
        sid = body.get("session_id")
        sid = str(sid) if sid is not None else None
        job = body.get("job")
        steps = self._plan(action, sid, job is not None)
        if isinstance(steps, str):
            return {"status": "rejected", "detail": steps, "state": self.state}
        out: dict[str, Any] = {"status": "acked", "steps": [], "state": self.state}
        # steps before a new job (rearm, stop) act on the job still loaded, i.e. the previous
        # session's: naming the new session there makes the controller refuse the rearm
        loaded_sid = self.session_id if "job" in steps else sid
        for step in steps:
            if step == "job":
                loaded_sid = sid
            res = await (
                self._job(job) if step == "job" and job else self._command(step, loaded_sid)
            )
            out["steps"].append(step)
            if res["status"] != "acked":
                return {**res, "steps": out["steps"], "state": self.state}
            out["ms"] = out.get("ms", 0.0) + float(res.get("ms", 0.0))
        return out

    def _plan(self, action: str, sid: str | None, has_job: bool) -> list[str] | str:
        """The messages an action takes from the robot's last reported state, or a refusal.

        A job enters the controller only in idle; after a stop, ``rearm`` leads to armed and
        ``stop`` back to idle, so a NEW session after an e-stop is armed with rearm, stop,
        job, arm (the protocol has no reset command)."""
        st = self.state or IDLE
        new_job = has_job and sid is not None and sid not in self.jobs
        if action == "estop":
            return ["estop"]
        if action == "rearm":
            return ["rearm"] if st in (HOLDING, ESTOPPED) else []
        if action == "arm":
            if st in (HOLDING, ESTOPPED):
                return ["rearm", "stop", "job", "arm"] if new_job else ["rearm"]
            if st == IDLE:
                return (["job"] if has_job else []) + ["arm"]
            if st == ARMED:
                return ["stop", "job", "arm"] if new_job else []
            return f"the robot is {st}; arm applies to an idle or stopped robot"
        if action == "start":
            if st == IDLE:
                return (["job"] if has_job else []) + ["arm", "start"]
            if st == ARMED:
                return ["stop", "job", "arm", "start"] if new_job else ["start"]
            if st == RUNNING and not new_job:
                return []
            return f"the robot is {st}: arm it again first (POST .../arm)"
        if action == "pause":
            return ["pause"] if st != PAUSED else []
        if action == "resume":
            if st == PAUSED:
                return ["resume"]
            if st == ARMED:
                return ["start"]
            if st == RUNNING:
                return []
            return f"the robot is {st}: arm it again first (POST .../arm), then resume"
        if action in ("stop", "complete", "abort"):
            return ["stop"] if st in (ARMED, RUNNING, PAUSED) else []
        return f"unknown action {action!r}"


class Hub:
    """The robot links this process holds, by robot id (thread-safe)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._conns: dict[str, RobotConnection] = {}

    def attach(self, conn: RobotConnection) -> RobotConnection | None:
        """Make ``conn`` the robot's link; returns the one it replaces (to be closed)."""
        with self._lock:
            old = self._conns.get(conn.key)
            self._conns[conn.key] = conn
        return old

    def detach(self, conn: RobotConnection) -> bool:
        """Forget ``conn``; False if a newer link already replaced it."""
        with self._lock:
            if self._conns.get(conn.key) is conn:
                del self._conns[conn.key]
                return True
        return False

    def get(self, robot_id: uuid.UUID | str) -> RobotConnection | None:
        with self._lock:
            return self._conns.get(str(robot_id))

    def all(self) -> list[RobotConnection]:
        with self._lock:
            return list(self._conns.values())


class LinkService:
    """Everything the link needs per app: settings, database, bus and hub."""

    def __init__(self, database: Database, bus: LiveBus, settings: LinkSettings) -> None:
        self.database = database
        self.bus = bus
        self.settings = settings
        self.hub = Hub()

    async def run_db(self, fn: Callable[..., T], *args: Any) -> T:
        """Run blocking database work in a worker thread (the event loop never blocks)."""
        return await anyio.to_thread.run_sync(fn, *args)

    async def run_write(self, fn: Callable[..., T], *args: Any) -> T:
        """:meth:`run_db` for work that WRITES: on SQLite it first queues for this process's
        write turn without holding a thread, like the requests and the telemetry ingest do.
        Outside the turn a writer meets the turn holders in SQLite's busy handler, which polls
        with back-off and loses every race to them: under 20 robots' ingest such writes (a
        robot's state mapping, its last-seen stamp) failed with "database is locked" after the
        10 s busy timeout, and the session changes they carried were lost. No-op on PostgreSQL.
        """
        held = await self.database.acquire_turn()
        try:
            return await anyio.to_thread.run_sync(fn, *args)
        finally:
            if held:
                self.database.release_turn()

    async def request(self, robot_id: uuid.UUID | str, body: dict[str, Any]) -> dict[str, Any]:
        """Send an operator action to the robot's holder (any process). ``{"status":
        "offline"}`` when no process holds the robot."""
        timeout = self.settings.command_timeout_s * 4 + 1.0  # a sequence is up to 3 exchanges
        answer = await self.bus.request(str(robot_id), body, timeout)
        return {"status": "offline"} if answer is None else answer

    async def close(self) -> None:
        for conn in self.hub.all():
            await conn.close(1001, "server shutting down")
        await self.bus.close()


_CREATE_LOCK = threading.Lock()


def get_link(app: Any) -> LinkService:
    """The app's :class:`LinkService`, created on first use from ``app.state`` (``db``,
    ``settings.redis_url``; ``app.state.link_settings`` overrides the link settings)."""
    link: LinkService | None = getattr(app.state, "link", None)
    if link is not None:
        return link
    with _CREATE_LOCK:
        link = getattr(app.state, "link", None)
        if link is None:
            settings = getattr(app.state, "link_settings", None) or LinkSettings()
            redis_url = getattr(app.state.settings, "redis_url", None)
            link = LinkService(app.state.db, make_bus(redis_url), settings)
            app.state.link = link
    return link
