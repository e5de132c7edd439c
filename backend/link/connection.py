"""One controller's WebSocket, from the handshake to the cleanup.

Handshake (refusals send an ``ErrorMsg`` with the reason, then close with the code below):

1. ``Authorization: Bearer rt_<robot id>_<secret>`` on the upgrade request (the per-robot
   token; the protocol carries no credentials) -> else ``unauthenticated``, close 4401;
2. the first message, within ``hello_timeout_s``, must be a binary ``Hello`` -> else 4400;
   ``check_compatible`` -> ``incompatible``, close 4426; ``Hello.robot_id`` must name the
   token's robot (its UUID or its serial) -> else ``unauthenticated``, close 4403; the config
   version the robot reports (its robot file's ``config_version``, e.g. ``pneumarm-2022``) is
   stored on its row (``reported_config_version``) and must equal the record's
   ``config_version`` -> else ``rejected`` naming both, close 4409;
3. ``Welcome`` with the heartbeat interval and timeout; the robot is online.

Then every frame is validated: binary only, at most ``max_frame_bytes``, decoded by
``controller.protocol.decode``; message ids must increase (an id already seen is
``replayed``, a lower one ``out_of_order``). Telemetry batches are exempt from the id rule:
they are idempotent by (session, seq), so a controller may replay its spool byte for byte
after a reconnect. A rejected message gets an ``ErrorMsg`` and the link carries on; more than
``max_errors`` rejections within ``error_window_s`` close it (4429). Other close codes: 4000
replaced by a newer link of the same robot, 4408 silent controller, 1001 server shutdown.

Nothing here blocks the event loop: database work runs in worker threads, in order, through a
per-link queue (state mapping, events) and the ingest worker (telemetry).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from starlette.websockets import WebSocket

from backend.core.errors import AuthenticationError
from backend.link import liveness, mapping, session_locks
from backend.link.hub import LinkService, RobotConnection
from backend.link.ingest import Ingestor
from backend.link.mapping import RobotRef
from backend.sessions.service import UNSET, terminal_summary
from controller.protocol import (
    PROTOCOL_VERSION,
    TELEMETRY_DTYPES,
    Ack,
    ErrorMsg,
    Event,
    Heartbeat,
    Hello,
    Message,
    ProtocolError,
    StateMsg,
    TelemetryBatch,
    Welcome,
    check_compatible,
    decode,
    encode,
)

__all__ = ["serve_robot"]

log = logging.getLogger("pneumarm.link")
SERVER_VERSION = "0.1.0"
LIVE_CHANNELS = (
    "q_ref_shoulder",
    "q_ref_elbow",
    "q_shoulder",
    "q_elbow",
    "qd_shoulder",
    "qd_elbow",
    "p_sh_flex",
    "p_sh_ext",
    "p_el_flex",
    "p_el_ext",
    "u_sh_flex",
    "u_sh_ext",
    "u_el_flex",
    "u_el_ext",
    "state",
    "safety",
)


class Refused(Exception):
    def __init__(self, code: str, message: str, close_code: int) -> None:
        super().__init__(message)
        self.code, self.message, self.close_code = code, message, close_code


def _bearer(ws: WebSocket) -> str:
    scheme, _, cred = ws.headers.get("authorization", "").partition(" ")
    if scheme.lower() != "bearer" or not cred.strip():
        raise Refused("unauthenticated", "send 'Authorization: Bearer <robot token>'", 4401)
    return cred.strip()


def _authenticate(link: LinkService, token: str) -> RobotRef:
    from backend.auth.service import authenticate_robot_token

    with link.database.reader() as db:
        try:
            robot = authenticate_robot_token(db, token)
        except AuthenticationError as exc:
            raise Refused("unauthenticated", str(exc.detail or exc), 4401) from None
        return RobotRef(robot.id, robot.clinic_id, robot.serial, robot.config_version)


def _names_robot(hello_id: str, robot: RobotRef) -> bool:
    if hello_id == robot.serial:
        return True
    try:
        return uuid.UUID(hello_id) == robot.id
    except ValueError:
        return False


@dataclass(frozen=True)
class _DbJob:
    """Database work of a link: ``run`` in a write transaction (the write turn held), after
    ``prepare`` (if any) in a worker thread without it, whose result ``run`` gets; mapped after
    a console transition of ``session_id`` in flight (:mod:`backend.link.session_locks`)."""

    run: Callable[..., Any]
    session_id: str | None = None
    prepare: Callable[[], Any] | None = None


class _Link:
    """The state of one accepted link (see the module doc)."""

    def __init__(self, link: LinkService, ws: WebSocket, robot: RobotRef, hello: Hello) -> None:
        self.link, self.ws, self.robot = link, ws, robot
        self.s = link.settings
        self.conn = RobotConnection(ws, robot.id, robot.clinic_id, robot.serial, self.s)
        self.last_id = hello.id
        self._recent: deque[int] = deque(maxlen=4096)
        self._recent_set: set[int] = set()
        self._errors: deque[float] = deque()
        self._db_q: asyncio.Queue[_DbJob | None] = asyncio.Queue()  # database work, in order
        self._live_next_t: float = -1.0
        self._live_session: str | None = None
        self._last_seen = 0.0
        self.ingest = Ingestor(
            link.database,
            robot,
            self._send_built,
            link.run_db,
            self.s.ingest_group_samples,
            gather_s=self.s.ingest_gather_s,
        )
        for sp in hello.spool:
            self.ingest.expect(sp.session_id, sp.first_unacked_seq)

    async def _send_built(self, build: Callable[[int], Message]) -> None:
        await self.conn.send(build(self.conn.next_id()))

    async def error(self, code: str, message: str, ref_id: int | None = None) -> bool:
        """Answer a rejected message; False when the abuse budget is exhausted."""
        now = time.monotonic()
        self._errors.append(now)
        while self._errors and now - self._errors[0] > self.s.error_window_s:
            self._errors.popleft()
        with contextlib.suppress(ConnectionError):
            await self._send_built(
                lambda i: ErrorMsg(id=i, code=code, message=message[:2000], ref_id=ref_id)
            )
        return len(self._errors) <= self.s.max_errors

    # --- receive loop --------------------------------------------------------------------

    async def receive_loop(self) -> str:
        while True:
            frame = await self.ws.receive()
            if frame["type"] == "websocket.disconnect":
                return f"closed by the controller (code {frame.get('code', 1000)})"
            self.conn.last_rx = time.monotonic()
            data = frame.get("bytes")
            if data is None:
                ok = await self.error("malformed", "binary frames only (msgpack)")
            else:
                try:
                    msg = decode(data, max_bytes=self.s.max_frame_bytes)
                except ProtocolError as exc:
                    ok = await self.error(exc.code, str(exc))
                else:
                    ok = await self.handle(msg)
            if not ok:
                await self.conn.close(4429, "too many invalid messages")
                return "closed for abuse (too many invalid messages)"

    def _check_id(self, msg: Message) -> str | None:
        if isinstance(msg, TelemetryBatch):
            return None
        if msg.id <= self.last_id:
            return (
                "replayed"
                if msg.id in self._recent_set or msg.id == self.last_id
                else "out_of_order"
            )
        self.last_id = msg.id
        if len(self._recent) == self._recent.maxlen:
            self._recent_set.discard(self._recent[0])
        self._recent.append(msg.id)
        self._recent_set.add(msg.id)
        return None

    async def handle(self, msg: Message) -> bool:
        problem = self._check_id(msg)
        if problem is not None:
            return await self.error(
                problem, f"message id {msg.id} is not above the last one ({self.last_id})", msg.id
            )
        if isinstance(msg, Heartbeat):
            pass
        elif isinstance(msg, TelemetryBatch):
            self.ingest.submit(msg)
            await self._live_telemetry(msg)
        elif isinstance(msg, Ack | ErrorMsg):
            if not self.conn.resolve(msg) and isinstance(msg, ErrorMsg):
                log.info("robot %s error: %s %s", self.robot.serial, msg.code, msg.message)
        elif isinstance(msg, StateMsg):
            await self._state(msg)
        elif isinstance(msg, Event):
            db = self.link.database
            self._db_q.put_nowait(_DbJob(lambda: mapping.record_event(db, self.robot, msg)))
        elif isinstance(msg, Hello):
            return await self.error("rejected", "hello was already received on this link", msg.id)
        else:
            return await self.error(
                "rejected", f"{msg.type} messages go to robots, not the server", msg.id
            )
        now = time.monotonic()
        if now - self._last_seen > self.s.seen_every_s:
            self._last_seen = now
            state = self.conn.state
            db = self.link.database
            self._db_q.put_nowait(_DbJob(lambda: mapping.seen(db, self.robot, state)))
        return True

    async def _state(self, msg: StateMsg) -> None:
        prev, prev_sid = self.conn.state, self.conn.session_id
        changed = msg.state != prev or msg.session_id != self.conn.session_id
        self.conn.state, self.conn.session_id, self.conn.job_id = (
            msg.state,
            msg.session_id,
            msg.job_id,
        )
        await self.publish(
            {
                "type": "state",
                "robot_id": str(self.robot.id),
                "state": msg.state,
                "session_id": msg.session_id,
                "t": msg.t,
                "alarms": list(msg.alarms),
                "q": list(msg.q) if msg.q else None,
            }
        )
        if changed:
            named = msg
            if msg.state == "idle" and msg.session_id is None and prev_sid is not None:
                # a controller drops the job when it ends (running -> idle): its idle report
                # names no session, so the change belongs to the session it was running
                named = msg.model_copy(update={"session_id": prev_sid})
            database, robot = self.link.database, self.robot
            prepare = None
            if named.state in mapping.ENDING_STATES and named.session_id is not None:
                sid = uuid.UUID(named.session_id)  # validated by the protocol

                def prepare() -> Any:  # outside the write turn: decoding a session's telemetry
                    return terminal_summary(database, robot.clinic_id, sid)

            self._db_q.put_nowait(
                _DbJob(
                    lambda pre=UNSET: mapping.apply_state(database, robot, prev, named, pre),
                    named.session_id,  # mapped after a console transition of it in flight
                    prepare,
                )
            )

    async def _live_telemetry(self, b: TelemetryBatch) -> None:
        """Decimate to ``live_rate_hz`` and fan out (NaN -> None, JSON-friendly)."""
        t = np.frombuffer(b.channels["t"], dtype=TELEMETRY_DTYPES["t"]).astype(np.float64)
        period = 1.0 / self.s.live_rate_hz
        if b.session_id != self._live_session:  # each session's clock starts at 0
            self._live_session = b.session_id
            self._live_next_t = -1.0
        picked: list[int] = []
        for i, ti in enumerate(t):
            if ti >= self._live_next_t:
                picked.append(i)
                self._live_next_t = float(ti) + period
        if not picked:
            return
        idx = np.asarray(picked)
        chans = {}
        for name in LIVE_CHANNELS:
            v = np.frombuffer(b.channels[name], dtype="<f4")[idx].astype(np.float64)
            chans[name] = [None if not np.isfinite(x) else round(float(x), 6) for x in v]
        await self.publish(
            {
                "type": "telemetry",
                "robot_id": str(self.robot.id),
                "session_id": b.session_id,
                "seq": [b.seq_start + int(i) for i in idx],
                "t": [round(float(x), 4) for x in t[idx]],
                "channels": chans,
            }
        )

    async def publish(self, msg: dict[str, Any]) -> None:
        try:
            await self.link.bus.publish(str(self.robot.id), msg)
        except Exception as exc:  # viewers miss a frame; the robot link carries on
            log.warning("live publish failed: %s", type(exc).__name__)

    async def db_worker(self) -> None:
        """Run queued database work in order, in a worker thread; publish what it returns."""
        while True:
            item = await self._db_q.get()
            if item is None:
                return
            try:
                async with session_locks.holding(item.session_id):
                    out = await self._run(item)
            except Exception:
                log.exception("robot %s: database work failed", self.robot.serial)
                continue
            for m in out or ():
                await self.publish(m)

    async def _run(self, item: _DbJob) -> Any:
        if item.prepare is None:
            return await self.link.run_write(item.run)
        await self.ingest.settle()  # the robot's last samples are stored first
        pre = await self.link.run_db(item.prepare)  # no write turn held
        return await self.link.run_write(item.run, pre)

    async def finish_db(self, timeout: float) -> None:
        self._db_q.put_nowait(None)


async def _refuse(ws: WebSocket, code: str, message: str, close_code: int) -> None:
    with contextlib.suppress(Exception):
        err = ErrorMsg(id=1, code=code, message=message[:2000])
        await ws.send_bytes(encode(err))
        await ws.close(code=close_code, reason=message[:120])


async def _handshake(link: LinkService, ws: WebSocket) -> tuple[RobotRef, Hello]:
    robot = await link.run_db(_authenticate, link, _bearer(ws))
    try:
        frame = await asyncio.wait_for(ws.receive(), link.settings.hello_timeout_s)
    except TimeoutError:
        raise Refused("rejected", "no hello within the hello timeout", 4400) from None
    if frame["type"] == "websocket.disconnect":
        raise ConnectionError("closed before hello")
    data = frame.get("bytes")
    if data is None:
        raise Refused("malformed", "binary frames only (msgpack)", 4400)
    try:
        hello = decode(data, max_bytes=link.settings.max_frame_bytes)
    except ProtocolError as exc:
        raise Refused(exc.code, str(exc), 4400) from None
    if not isinstance(hello, Hello):
        raise Refused("rejected", f"the first message must be hello, not {hello.type}", 4400)
    try:
        check_compatible(hello)
    except ProtocolError as exc:
        raise Refused("incompatible", str(exc), 4426) from None
    if not _names_robot(hello.robot_id, robot):
        raise Refused(
            "unauthenticated",
            f"this token belongs to robot {robot.serial} ({robot.id}), not {hello.robot_id!r}",
            4403,
        )
    reported = hello.robot_config_version
    want = await link.run_write(_record_config, link, robot, reported)
    if want and reported != want:
        raise Refused(
            "rejected",
            f"robot config version mismatch: the controller of robot {robot.serial} runs config"
            f" {reported!r}, the console's record expects {want!r}. If the robot was rebuilt,"
            f" set the record's config_version (PATCH /api/v1/robots/{robot.id}); otherwise"
            f" start the controller with the robot file of {want!r}",
            4409,
        )
    return robot, hello


def _record_config(link: LinkService, robot: RobotRef, reported: str) -> str:
    """Store the config version the robot reported on its row (``reported_config_version``,
    accepted or not) and return the one its record expects (read now: a PATCH since the token
    check counts).

    The row is read without the write lock and written only when the reported version changed;
    the write is informative, so a busy database (20 robots reconnecting at once on SQLite)
    skips it with a warning instead of failing the handshake, which made reconnect storms feed
    themselves (found by the soak)."""
    from backend.link.repository import robot_by_id

    with link.database.reader() as db:
        r = robot_by_id(db, robot.id)
        if r is None:
            return robot.config_version
        want, stored = r.config_version, r.reported_config_version
    if stored == reported[:100]:
        return want
    try:
        with link.database.writer() as db:
            r = robot_by_id(db, robot.id, for_update=True)
            if r is not None:
                want = r.config_version
                r.reported_config_version = reported[:100]
                db.commit()
    except Exception as exc:  # OperationalError (locked), 503 from the gate, ...
        log.warning(
            "robot %s: could not store its reported config version now (%s)",
            robot.serial,
            type(exc).__name__,
        )
    return want


async def serve_robot(link: LinkService, ws: WebSocket) -> None:
    """The whole life of one controller link (see the module doc)."""
    await ws.accept()
    try:
        robot, hello = await _handshake(link, ws)
    except Refused as r:
        log.info("robot link refused: %s", r.message)
        await _refuse(ws, r.code, r.message, r.close_code)
        return
    except ConnectionError:
        return
    s = link.settings
    lk = _Link(link, ws, robot, hello)
    conn = lk.conn
    welcome = Welcome(
        id=conn.next_id(),
        protocol_version=PROTOCOL_VERSION,
        server_version=SERVER_VERSION,
        heartbeat_interval_s=s.heartbeat_interval_s,
        heartbeat_timeout_s=s.heartbeat_timeout_s,
    )

    def _taken_over() -> None:
        conn.replaced = True
        conn.close_soon(4000, "replaced by a newer link of the same robot")

    # Reachable (hub + bus) BEFORE the Welcome goes out, and the Welcome sent under the link's
    # send lock: a command (an e-stop) issued the moment the controller thinks it is online
    # finds the link and is sent right after the Welcome, never answered "offline".
    async with conn.send_lock:
        old = link.hub.attach(conn)
        lease = await link.bus.hold_robot(conn.key, conn.handle, _taken_over)
        try:
            await ws.send_bytes(encode(welcome))
            sent = True
        except Exception:  # gone right after its hello
            sent = False
    if old is not None:  # the robot opened a new link: the old one is stale either way
        old.replaced = True
        await old.close(4000, "replaced by a newer link of the same robot")
    if not sent:
        conn.closed = True
        await link.bus.release(lease)
        link.hub.detach(conn)
        return
    await link.run_write(mapping.robot_online, link.database, robot, hello.software_version)
    await lk.publish({"type": "link", "robot_id": str(robot.id), "online": True})
    log.info(
        "robot %s online (protocol v%d, %s)",
        robot.serial,
        hello.protocol_version,
        hello.software_version,
    )
    tasks = {
        "recv": asyncio.create_task(lk.receive_loop()),
        "watchdog": asyncio.create_task(liveness.watchdog(conn, s.offline_timeout_s)),
        "heartbeats": asyncio.create_task(liveness.heartbeats(conn, s.heartbeat_interval_s)),
    }
    ingest_task = asyncio.create_task(lk.ingest.run())
    db_task = asyncio.create_task(lk.db_worker())
    reason = "link ended"
    try:
        done, _ = await asyncio.wait(
            [tasks["recv"], tasks["watchdog"]], return_when=asyncio.FIRST_COMPLETED
        )
        first = done.pop()
        exc = first.exception()
        if exc is not None:
            log.error("robot %s link failed", robot.serial, exc_info=exc)
            reason = f"link error ({type(exc).__name__})"
        else:
            reason = str(first.result())
        if first is tasks["watchdog"]:
            await conn.close(4408, "controller silent: heartbeat timeout")
    except asyncio.CancelledError:
        reason = "server shutting down"
        raise
    finally:
        conn.closed = True
        conn.fail_pending()
        for t in tasks.values():
            t.cancel()
        await link.bus.release(lease)
        current = link.hub.detach(conn)
        ingest_task.cancel()
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await ingest_task
        with contextlib.suppress(Exception):
            await lk.ingest.drain()  # keep everything received
        await lk.finish_db(5.0)
        with contextlib.suppress(asyncio.CancelledError, Exception):
            await asyncio.wait_for(db_task, 5.0)
        if current and not conn.replaced:
            await liveness.go_offline(link, robot, reason)
        with contextlib.suppress(Exception):
            await conn.close(1000, "bye")
