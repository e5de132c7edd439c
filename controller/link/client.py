"""The controller's WebSocket client: connect, authenticate, handshake, validate, reconnect.

One :class:`LinkClient` per controller process, on the asyncio side (never in the control
thread). :meth:`LinkClient.run` loops forever until stopped:

1. connect to :func:`controller.link.config.link_url` with ``Authorization: Bearer <token>``
   on the upgrade request (``wss://``: TLS with certificate and host-name verification, the
   system trust store or ``ca_file``);
2. send the handler's ``Hello`` (capabilities, robot config version, spool status) and wait for
   ``Welcome`` (or the server's ``ErrorMsg`` refusal, which is logged with its reason and
   retried like any failure); a Welcome of another protocol version is refused here too;
3. run the link: a reader, a heartbeat sender (``Welcome.heartbeat_interval_s``) and a silence
   watchdog (no valid server message for ``link_timeout`` -> close, reconnect). The server's
   Heartbeats (and its Welcome) are handed to ``on_heartbeat``, which feeds the runtime's
   200 ms safety watchdog; other messages do not feed it;
4. on any failure: wait an exponential backoff with jitter (``backoff_initial`` doubling up to
   ``backoff_max``; reset after a Welcome) and go to 1.

Every inbound frame is validated before the handler sees it. Binary only; at most
``max_frame_bytes``; :func:`controller.protocol.decode`; message ids strictly increasing on a
link (a repeated id is ``replayed``, a lower one ``out_of_order``); no second Welcome, no
Hello. A rejected frame is answered with an ``ErrorMsg`` naming what was wrong (and reported
to the handler, which raises a local event); the link carries on. More than ``max_errors``
rejections within ``error_window`` close the link (a broken or hostile peer). The one
exception: an ``estop`` Command with a bad id is still delivered, because stopping is always
the safe direction (it is reported, not answered with an error).
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import random
import ssl
import time
from collections import deque
from collections.abc import Callable, Coroutine
from functools import partial
from typing import Any, Protocol

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import (
    ConnectionClosed,
    InvalidHandshake,
    InvalidURI,
    WebSocketException,
)

from controller.link.config import LinkConfig
from controller.protocol import (
    PROTOCOL_VERSION,
    Command,
    ErrorMsg,
    Heartbeat,
    Hello,
    Message,
    ProtocolError,
    Welcome,
    decode,
    encode,
)

__all__ = ["Connection", "LinkClient", "LinkHandler", "LinkRefused", "backoff_delay"]

log = logging.getLogger("pneumarm.controller.link")


def _heartbeat(seq: int, msg_id: int) -> Heartbeat:
    return Heartbeat(id=msg_id, seq=seq, t_sent=time.monotonic())


class LinkRefused(ConnectionError):
    """The server refused the handshake (``code`` from ErrorMsg.code, its message)."""

    def __init__(self, code: str, message: str) -> None:
        self.code = code
        super().__init__(f"server refused the link ({code}): {message}")


def backoff_delay(attempt: int, initial: float, cap: float, rng: random.Random) -> float:
    """Delay before reconnect attempt ``attempt`` (0-based), s: "equal jitter", i.e. half of
    min(cap, initial * 2**attempt) plus a uniform random part of the other half."""
    d = min(cap, initial * (2.0 ** min(attempt, 30)))
    return d / 2.0 + rng.uniform(0.0, d / 2.0)


class Connection:
    """One established link (after Welcome). Sends are serialised; ids are assigned inside the
    send lock so they reach the server strictly increasing."""

    def __init__(self, ws: ClientConnection, welcome: Welcome, ids: Callable[[], int]) -> None:
        self.ws = ws
        self.welcome = welcome
        self.next_id = ids
        self.closed = False
        self._lock = asyncio.Lock()
        self._tasks: list[asyncio.Task[Any]] = []

    async def send(self, build: Callable[[int], Message]) -> None:
        """Send ``build(id)``; raises ConnectionError once the link is gone."""
        async with self._lock:
            msg = build(self.next_id())
            await self._write(encode(msg))

    async def send_bytes(self, data: bytes) -> None:
        """Send an already encoded message (a spooled telemetry batch)."""
        async with self._lock:
            await self._write(data)

    async def _write(self, data: bytes) -> None:
        if self.closed:
            raise ConnectionError("link closed")
        try:
            await self.ws.send(data)
        except (ConnectionClosed, OSError) as exc:
            self.closed = True
            raise ConnectionError(f"send failed: {type(exc).__name__}") from None

    def spawn(self, coro: Coroutine[Any, Any, Any]) -> asyncio.Task[Any]:
        """A task that lives as long as this connection (cancelled when it ends)."""
        task = asyncio.get_running_loop().create_task(coro)
        self._tasks.append(task)
        return task

    async def close(self) -> None:
        self.closed = True
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        self._tasks.clear()


class LinkHandler(Protocol):
    """What the client needs from the agent."""

    def hello(self, msg_id: int) -> Hello: ...

    async def on_connected(self, conn: Connection) -> None: ...

    async def on_message(self, conn: Connection, msg: Message, rx_ns: int) -> None: ...

    def on_heartbeat(self) -> None: ...

    def on_rejected(self, code: str, message: str) -> None: ...

    async def on_disconnected(self, reason: str) -> None: ...


class LinkClient:
    """See the module docstring. ``status`` is one of "stopped", "connecting", "connected",
    "backoff"; ``connects`` counts Welcomes, ``rejected`` the inbound frames refused."""

    def __init__(
        self, config: LinkConfig, handler: LinkHandler, rng: random.Random | None = None
    ) -> None:
        self.config = config
        self.handler = handler
        self.rng = rng or random.Random()
        self._ids = itertools.count(time.time_ns() // 1000)
        self.status = "stopped"
        self.connects = 0
        self.rejected = 0
        self.last_error = ""
        self.conn: Connection | None = None
        self._errors: deque[float] = deque()

    def next_id(self) -> int:
        """The next message id (strictly increasing for the life of the process)."""
        return next(self._ids)

    # ------------------------------------------------------------------ the loop

    async def run(self, stop: asyncio.Event) -> None:
        """Connect, serve, reconnect with backoff, until ``stop`` is set."""
        attempt = 0
        while not stop.is_set():
            self.status = "connecting"
            welcomed = False
            try:
                reason = await self._serve_once(stop)
                welcomed = True
            except LinkRefused as exc:
                reason = str(exc)
                log.error("%s", reason)
            except (OSError, ConnectionError, InvalidHandshake, InvalidURI, ProtocolError) as exc:
                reason = f"{type(exc).__name__}: {exc}"
            except TimeoutError:
                reason = "timed out connecting to the server"
            except WebSocketException as exc:
                reason = f"{type(exc).__name__}: {exc}"
            except Exception as exc:  # never let the link die: log it, back off, retry
                reason = f"unexpected {type(exc).__name__}: {exc}"
                log.exception("link failure")
            self.last_error = reason
            if welcomed:
                attempt = 0
            if stop.is_set():
                break
            self.status = "backoff"
            delay = backoff_delay(
                attempt, self.config.backoff_initial, self.config.backoff_max, self.rng
            )
            attempt += 1
            log.info("link down (%s); reconnecting in %.2f s", reason, delay)
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(stop.wait(), delay)
        self.status = "stopped"

    def _ssl(self, url: str) -> ssl.SSLContext | None:
        if not url.startswith("wss://"):
            return None
        ctx = ssl.create_default_context(cafile=self.config.ca_file)
        ctx.check_hostname = True
        ctx.verify_mode = ssl.CERT_REQUIRED
        return ctx

    async def _handshake(self, ws: ClientConnection) -> Welcome:
        cfg = self.config
        with contextlib.suppress(ConnectionClosed):  # a refusal may close before our hello
            await ws.send(encode(self.handler.hello(self.next_id())))
        try:
            frame = await asyncio.wait_for(ws.recv(), cfg.open_timeout)
        except ConnectionClosed as exc:
            raise LinkRefused("rejected", f"closed before welcome ({exc})") from None
        if not isinstance(frame, bytes):
            raise LinkRefused("malformed", "the server's first frame is not binary")
        first = decode(frame, max_bytes=cfg.max_frame_bytes)
        if isinstance(first, ErrorMsg):
            raise LinkRefused(first.code, first.message)
        if not isinstance(first, Welcome):
            raise LinkRefused("rejected", f"expected welcome, got {first.type}")
        if first.protocol_version != PROTOCOL_VERSION:
            raise LinkRefused(
                "incompatible",
                f"server speaks protocol v{first.protocol_version}, this controller"
                f" v{PROTOCOL_VERSION}: upgrade the older side",
            )
        return first

    async def _serve_once(self, stop: asyncio.Event) -> str:
        """One connection, from connect to its end: why it ended (raises if not welcomed)."""
        cfg = self.config
        url = cfg.url
        ws = await asyncio.wait_for(
            connect(
                url,
                additional_headers={"Authorization": f"Bearer {cfg.token}"},
                ssl=self._ssl(url),
                max_size=2 * cfg.max_frame_bytes,
                compression=None,  # float32 telemetry barely compresses; spare the CPU
                ping_interval=None,
                open_timeout=cfg.open_timeout,
                close_timeout=1.0,
                user_agent_header=f"pneumarm-controller/{cfg.software_version}",
            ),
            cfg.open_timeout + 1.0,
        )
        conn: Connection | None = None
        reason = "link ended"
        try:
            welcome = await self._handshake(ws)
            conn = Connection(ws, welcome, self.next_id)
            self.conn = conn
            self.connects += 1
            self.status = "connected"
            self._errors.clear()
            self.handler.on_heartbeat()  # the Welcome proves the server alive, too
            log.info("link up: %s (server %s)", url, welcome.server_version)
            await self.handler.on_connected(conn)
            reason = await self._run_link(conn, stop)
            return reason
        finally:
            self.conn = None
            if conn is not None:
                await conn.close()
            with contextlib.suppress(Exception):
                if reason.startswith("silent"):
                    ws.transport.abort()  # a dead path: no closing handshake to wait for
                else:
                    await ws.close()
            if conn is not None:
                log.info("link down: %s", reason)
                await self.handler.on_disconnected(reason)

    async def _run_link(self, conn: Connection, stop: asyncio.Event) -> str:
        last_rx = [time.monotonic()]
        reader = asyncio.create_task(self._reader(conn, last_rx))
        beats = asyncio.create_task(self._heartbeats(conn))
        watch = asyncio.create_task(self._silence(conn, last_rx))
        stopper = asyncio.create_task(stop.wait())
        tasks = {reader, beats, watch, stopper}
        try:
            done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
            first = done.pop()
            if first is stopper:
                return "controller stopping"
            exc = first.exception()
            if exc is not None:
                return f"{type(exc).__name__}: {exc}"
            return str(first.result())
        finally:
            for t in tasks:
                t.cancel()
            for t in tasks:
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await t

    # ------------------------------------------------------------------ link tasks

    async def _heartbeats(self, conn: Connection) -> str:
        interval = conn.welcome.heartbeat_interval_s
        for seq in itertools.count():
            try:
                await conn.send(partial(_heartbeat, seq))
            except ConnectionError as exc:
                return f"heartbeat not sent: {exc}"
            await asyncio.sleep(interval)
        return "unreachable"  # pragma: no cover

    async def _silence(self, conn: Connection, last_rx: list[float]) -> str:
        timeout = max(self.config.link_timeout, 3.0 * conn.welcome.heartbeat_interval_s)
        step = min(0.05, timeout / 4)
        while True:
            silent = time.monotonic() - last_rx[0]
            if silent > timeout:
                return f"silent server: no valid message for {silent:.2f} s"
            await asyncio.sleep(step)

    async def _reader(self, conn: Connection, last_rx: list[float]) -> str:
        last_id = conn.welcome.id
        recent: deque[int] = deque(maxlen=4096)
        recent_set: set[int] = set()
        max_bytes = self.config.max_frame_bytes
        try:
            async for frame in conn.ws:
                rx_ns = time.perf_counter_ns()
                if not isinstance(frame, bytes):
                    if not await self.reject(conn, "malformed", "binary frames only (msgpack)"):
                        return "closed: too many invalid messages from the server"
                    continue
                try:
                    msg = decode(frame, max_bytes=max_bytes)
                except ProtocolError as exc:
                    if not await self.reject(conn, exc.code, str(exc)):
                        return "closed: too many invalid messages from the server"
                    continue
                problem = None
                if msg.id <= last_id:
                    problem = "replayed" if msg.id in recent_set else "out_of_order"
                elif isinstance(msg, Welcome | Hello):
                    problem = "rejected"
                if problem is not None:
                    if isinstance(msg, Command) and msg.type == "estop":
                        # stopping is always safe: execute it, report the anomaly
                        self.handler.on_rejected(
                            problem, f"e-stop with message id {msg.id} executed anyway"
                        )
                        await self.handler.on_message(conn, msg, rx_ns)
                        continue
                    why = (
                        f"{msg.type} is not a message the server sends after welcome"
                        if problem == "rejected"
                        else f"message id {msg.id} is not above the last one ({last_id})"
                    )
                    if not await self.reject(conn, problem, why, msg.id):
                        return "closed: too many invalid messages from the server"
                    continue
                last_id = msg.id
                if len(recent) == recent.maxlen:
                    recent_set.discard(recent[0])
                recent.append(msg.id)
                recent_set.add(msg.id)
                last_rx[0] = time.monotonic()
                if isinstance(msg, Heartbeat):
                    self.handler.on_heartbeat()
                    continue
                await self.handler.on_message(conn, msg, rx_ns)
        except ConnectionClosed as exc:
            return f"closed by the server ({exc})"
        return "closed by the server"

    async def reject(
        self, conn: Connection, code: str, message: str, ref: int | None = None
    ) -> bool:
        """Answer a rejected frame; False when the error budget is exhausted."""
        self.rejected += 1
        now = time.monotonic()
        errs = self._errors
        errs.append(now)
        while errs and now - errs[0] > self.config.error_window:
            errs.popleft()
        self.handler.on_rejected(code, message)
        with contextlib.suppress(ConnectionError):
            await conn.send(
                lambda i: ErrorMsg.model_validate(
                    {"id": i, "code": code, "message": message[:2000], "ref_id": ref}
                )
            )
        return len(errs) <= self.config.max_errors
