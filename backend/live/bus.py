"""The live bus: routes robot commands to whichever server process holds the robot's link, and
fans live robot data (state, events, decimated telemetry) out to console viewers on any process.

Two implementations behind :class:`LiveBus`:

- :class:`InProcessBus` (the embedded default, one server process): plain dictionaries. It is
  safe across event loops and threads (a handler or a subscription runs on the loop that
  registered it; calls from another loop are handed over with ``run_coroutine_threadsafe`` /
  ``call_soon_threadsafe``), so a synchronous endpoint in a worker thread or a test client with
  its own loop reaches a robot link living on another loop.
- :class:`RedisBus` (scale-out): Redis pub/sub (redis-py asyncio). Channels::

      pneumarm:cmd:<robot_id>    commands for a robot; only the process holding its link listens
      pneumarm:reply:<process>   answers to the commands this process sent
      pneumarm:live:<robot_id>   live data of a robot; every process with viewers listens

  ``PUBLISH`` answers how many processes received a command: zero means no process holds the
  robot's link (offline), so an offline robot is detected at once, without a presence registry.

Messages are plain dicts of msgpack-able values (str, int, float, bool, None, bytes, lists,
dicts). Commands are request/response: :meth:`LiveBus.request` returns the holder's answer, or
``None`` when no process holds the robot, or ``{"status": "timeout"}``.

Takeover: when a robot's link moves (it reconnected to another process while the old TCP
connection still looks alive), :meth:`LiveBus.hold_robot` announces it and the previous holder's
``on_takeover`` callback runs, so the stale link is closed and commands reach the new one only.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import uuid
from abc import ABC, abstractmethod
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import Any

import msgpack

__all__ = [
    "CommandHandler",
    "InProcessBus",
    "LiveBus",
    "RedisBus",
    "RobotLease",
    "Subscription",
    "make_bus",
]

log = logging.getLogger("pneumarm.live.bus")

Body = dict[str, Any]
CommandHandler = Callable[[Body], Awaitable[Body]]
"""``async handler(request) -> answer``: runs in the process holding the robot's link."""

SUBSCRIPTION_QUEUE = 256  # live messages buffered per viewer; the oldest are dropped beyond


class Subscription:
    """Live messages of one robot for one viewer: ``async for msg in sub`` (or :meth:`get`).

    A slow viewer never slows the robot link: when the queue is full the oldest message is
    dropped (``dropped`` counts them). :meth:`close` (or ``async with``) unsubscribes."""

    def __init__(self, robot_id: str, on_close: Callable[[Subscription], None]) -> None:
        self.robot_id = robot_id
        self.loop = asyncio.get_running_loop()
        self.queue: asyncio.Queue[Body] = asyncio.Queue(SUBSCRIPTION_QUEUE)
        self.dropped = 0
        self.closed = False
        self._on_close = on_close

    def _put(self, msg: Body) -> None:
        """Enqueue (on this subscription's loop)."""
        if self.closed:
            return
        if self.queue.full():
            with contextlib.suppress(asyncio.QueueEmpty):
                self.queue.get_nowait()
                self.dropped += 1
        self.queue.put_nowait(msg)

    def deliver(self, msg: Body) -> None:
        """Enqueue from any thread or loop."""
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is self.loop:
            self._put(msg)
        elif not self.loop.is_closed():
            self.loop.call_soon_threadsafe(self._put, msg)

    async def get(self, timeout: float | None = None) -> Body:
        return await asyncio.wait_for(self.queue.get(), timeout)

    def __aiter__(self) -> Subscription:
        return self

    async def __anext__(self) -> Body:
        return await self.queue.get()

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._on_close(self)

    async def __aenter__(self) -> Subscription:
        return self

    async def __aexit__(self, *exc: object) -> None:
        self.close()


@dataclass(eq=False)
class RobotLease:
    """This process holds ``robot_id``'s link; :meth:`LiveBus.release` gives it up."""

    robot_id: str
    handler: CommandHandler
    on_takeover: Callable[[], None]
    loop: asyncio.AbstractEventLoop
    lease_id: str = field(default_factory=lambda: uuid.uuid4().hex)


async def _on_loop(loop: asyncio.AbstractEventLoop, coro_fn: Callable[[], Awaitable[Body]]) -> Body:
    """Run ``coro_fn()`` on ``loop`` and await its result from the current loop."""
    if asyncio.get_running_loop() is loop:
        return await coro_fn()

    async def _run() -> Body:
        return await coro_fn()

    fut = asyncio.run_coroutine_threadsafe(_run(), loop)
    return await asyncio.wrap_future(fut)


def _call_soon(loop: asyncio.AbstractEventLoop, fn: Callable[[], None]) -> None:
    try:
        running = asyncio.get_running_loop()
    except RuntimeError:
        running = None
    if running is loop:
        fn()
    elif not loop.is_closed():
        loop.call_soon_threadsafe(fn)


class LiveBus(ABC):
    """Command routing and live fan-out (see the module doc)."""

    kind: str = "abstract"

    def __init__(self) -> None:
        self.process_id = uuid.uuid4().hex[:12]

    async def start(self) -> None:  # noqa: B027 (optional hook)
        """Connect (idempotent). The in-process bus needs nothing."""

    async def close(self) -> None:  # noqa: B027 (optional hook)
        """Disconnect and drop every lease and subscription."""

    @abstractmethod
    async def hold_robot(
        self, robot_id: str, handler: CommandHandler, on_takeover: Callable[[], None]
    ) -> RobotLease:
        """Route ``robot_id``'s commands to ``handler`` from now on (any previous holder, here
        or in another process, gets its ``on_takeover`` called)."""

    @abstractmethod
    async def release(self, lease: RobotLease) -> None:
        """Stop routing to ``lease`` (a no-op if another lease has taken over)."""

    @abstractmethod
    async def request(self, robot_id: str, body: Body, timeout: float) -> Body | None:
        """Send ``body`` to the holder of ``robot_id`` and return its answer; ``None`` when no
        process holds the robot; ``{"status": "timeout"}`` when no answer came in time."""

    @abstractmethod
    async def publish(self, robot_id: str, msg: Body) -> None:
        """Fan ``msg`` out to every viewer of ``robot_id`` on every process."""

    @abstractmethod
    async def subscribe(self, robot_id: str) -> Subscription:
        """A new viewer of ``robot_id``'s live messages."""

    def is_held_here(self, robot_id: str) -> bool:
        """Whether this process holds ``robot_id``'s link (cheap, local)."""
        return False


class InProcessBus(LiveBus):
    """One process: leases and subscriptions in dictionaries (thread- and loop-safe)."""

    kind = "inprocess"

    def __init__(self) -> None:
        super().__init__()
        self._lock = threading.Lock()
        self._leases: dict[str, RobotLease] = {}
        self._subs: dict[str, set[Subscription]] = {}

    async def hold_robot(
        self, robot_id: str, handler: CommandHandler, on_takeover: Callable[[], None]
    ) -> RobotLease:
        lease = RobotLease(robot_id, handler, on_takeover, asyncio.get_running_loop())
        with self._lock:
            old = self._leases.get(robot_id)
            self._leases[robot_id] = lease
        if old is not None:
            _call_soon(old.loop, old.on_takeover)
        return lease

    async def release(self, lease: RobotLease) -> None:
        with self._lock:
            if self._leases.get(lease.robot_id) is lease:
                del self._leases[lease.robot_id]

    def is_held_here(self, robot_id: str) -> bool:
        with self._lock:
            return robot_id in self._leases

    async def request(self, robot_id: str, body: Body, timeout: float) -> Body | None:
        with self._lock:
            lease = self._leases.get(robot_id)
        if lease is None:
            return None
        try:
            return await asyncio.wait_for(
                _on_loop(lease.loop, lambda: lease.handler(body)), timeout
            )
        except TimeoutError:
            return {"status": "timeout"}

    async def publish(self, robot_id: str, msg: Body) -> None:
        with self._lock:
            subs = list(self._subs.get(robot_id, ()))
        for sub in subs:
            sub.deliver(msg)

    async def subscribe(self, robot_id: str) -> Subscription:
        sub = Subscription(robot_id, self._unsubscribe)
        with self._lock:
            self._subs.setdefault(robot_id, set()).add(sub)
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._lock:
            subs = self._subs.get(sub.robot_id)
            if subs is not None:
                subs.discard(sub)
                if not subs:
                    del self._subs[sub.robot_id]

    async def close(self) -> None:
        with self._lock:
            self._leases.clear()
            subs = [s for group in self._subs.values() for s in group]
            self._subs.clear()
        for s in subs:
            s.closed = True


_PREFIX = "pneumarm"


def _pack(obj: Body) -> bytes:
    data: bytes = msgpack.packb(obj, use_bin_type=True)
    return data


def _unpack(data: bytes) -> Body:
    obj = msgpack.unpackb(data, raw=False)
    if not isinstance(obj, dict):
        raise ValueError("bus message must be a map")
    return obj


class RedisBus(LiveBus):
    """Redis pub/sub (see the module doc). All of its work runs on the loop that started it
    (its *home*: redis-py connections belong to one loop); a call from another loop (the 3D
    view runs on its own thread) is handed over to the home loop, and a subscription made there
    still delivers on the caller's loop."""

    kind = "redis"

    def __init__(self, url: str) -> None:
        super().__init__()
        self.url = url
        self._client: Any = None
        self._pubsub: Any = None
        self._reader: asyncio.Task[None] | None = None
        self._start_lock: asyncio.Lock | None = None
        self._leases: dict[str, RobotLease] = {}
        self._subs: dict[str, set[Subscription]] = {}
        self._pending: dict[str, asyncio.Queue[Body]] = {}
        self._tasks: set[asyncio.Task[Any]] = set()
        self._reply_channel = f"{_PREFIX}:reply:{self.process_id}"
        self._home: asyncio.AbstractEventLoop | None = None

    async def _at_home(self, coro_fn: Callable[[], Awaitable[Any]]) -> Any:
        """Run ``coro_fn()`` on the home loop (at once when already there, or not started)."""
        home = self._home
        if home is None or home.is_closed() or asyncio.get_running_loop() is home:
            return await coro_fn()

        async def _run() -> Any:
            return await coro_fn()

        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(_run(), home))

    def _cmd(self, robot_id: str) -> str:
        return f"{_PREFIX}:cmd:{robot_id}"

    def _live(self, robot_id: str) -> str:
        return f"{_PREFIX}:live:{robot_id}"

    async def start(self) -> None:
        if self._start_lock is None:
            self._start_lock = asyncio.Lock()
        async with self._start_lock:
            if self._client is not None:
                return
            import redis.asyncio as aioredis

            self._home = asyncio.get_running_loop()
            client = aioredis.Redis.from_url(self.url, socket_connect_timeout=5)
            await client.ping()
            pubsub = client.pubsub(ignore_subscribe_messages=True)
            await pubsub.subscribe(self._reply_channel)
            self._client, self._pubsub = client, pubsub
            self._reader = asyncio.create_task(self._read(), name="redis-bus-reader")
            log.info("live bus: redis at %s, process %s", _safe_url(self.url), self.process_id)

    async def close(self) -> None:
        if self._reader is not None:
            self._reader.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await self._reader
            self._reader = None
        for t in list(self._tasks):
            t.cancel()
        if self._pubsub is not None:
            with contextlib.suppress(Exception):
                await self._pubsub.aclose()
        if self._client is not None:
            with contextlib.suppress(Exception):
                await self._client.aclose()
        self._client = self._pubsub = None
        self._leases.clear()
        for group in self._subs.values():
            for s in group:
                s.closed = True
        self._subs.clear()

    async def _read(self) -> None:
        while True:
            try:
                msg = await self._pubsub.get_message(timeout=1.0)
            except asyncio.CancelledError:
                raise
            except Exception as exc:  # connection hiccup: redis-py reconnects on next call
                log.warning("live bus: redis read failed (%s); retrying", type(exc).__name__)
                await asyncio.sleep(0.2)
                continue
            if msg is None or msg.get("type") != "message":
                continue
            channel = msg["channel"]
            channel = channel.decode() if isinstance(channel, bytes) else str(channel)
            try:
                body = _unpack(msg["data"])
            except Exception:
                log.warning("live bus: undecodable message on %s dropped", channel)
                continue
            self._route(channel, body)

    def _route(self, channel: str, body: Body) -> None:
        _, kind, key = channel.split(":", 2)
        if kind == "reply":
            pending = self._pending.get(str(body.get("req_id")))
            if pending is not None:
                pending.put_nowait(body)
        elif kind == "live":
            for sub in list(self._subs.get(key, ())):
                sub.deliver(body)
        elif kind == "cmd":
            lease = self._leases.get(key)
            if lease is None:
                return
            if body.get("kind") == "takeover":
                if body.get("lease_id") != lease.lease_id:
                    del self._leases[key]
                    self._spawn(self._unsub(self._cmd(key)))
                    lease.on_takeover()
                return
            self._spawn(self._serve(lease, body))

    def _spawn(self, coro: Awaitable[Any]) -> None:
        task = asyncio.ensure_future(coro)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)

    async def _unsub(self, channel: str) -> None:
        with contextlib.suppress(Exception):
            await self._pubsub.unsubscribe(channel)

    async def _serve(self, lease: RobotLease, envelope: Body) -> None:
        try:
            answer = await lease.handler(envelope.get("body") or {})
        except Exception as exc:
            log.exception("live bus: command handler failed")
            answer = {"status": "error", "detail": f"{type(exc).__name__}"}
        reply = {"req_id": envelope.get("req_id"), "body": answer}
        with contextlib.suppress(Exception):
            await self._client.publish(str(envelope.get("reply_to")), _pack(reply))

    async def hold_robot(
        self, robot_id: str, handler: CommandHandler, on_takeover: Callable[[], None]
    ) -> RobotLease:
        await self.start()
        lease = RobotLease(robot_id, handler, on_takeover, asyncio.get_running_loop())
        old = self._leases.get(robot_id)
        self._leases[robot_id] = lease
        if old is not None:
            old.on_takeover()
        else:
            await self._pubsub.subscribe(self._cmd(robot_id))
        await self._client.publish(
            self._cmd(robot_id), _pack({"kind": "takeover", "lease_id": lease.lease_id})
        )
        return lease

    async def release(self, lease: RobotLease) -> None:
        if self._leases.get(lease.robot_id) is lease:
            del self._leases[lease.robot_id]
            if self._pubsub is not None:
                await self._unsub(self._cmd(lease.robot_id))

    def is_held_here(self, robot_id: str) -> bool:
        return robot_id in self._leases

    async def request(self, robot_id: str, body: Body, timeout: float) -> Body | None:
        answer: Body | None = await self._at_home(lambda: self._request(robot_id, body, timeout))
        return answer

    async def _request(self, robot_id: str, body: Body, timeout: float) -> Body | None:
        await self.start()
        req_id = uuid.uuid4().hex
        queue: asyncio.Queue[Body] = asyncio.Queue()
        self._pending[req_id] = queue
        try:
            envelope = {
                "kind": "request",
                "req_id": req_id,
                "reply_to": self._reply_channel,
                "body": body,
            }
            receivers = int(await self._client.publish(self._cmd(robot_id), _pack(envelope)))
            if receivers == 0:
                return None
            loop = asyncio.get_running_loop()
            deadline = loop.time() + timeout
            last: Body | None = None
            for _ in range(receivers):  # a stale holder may answer "not delivered" first
                remaining = deadline - loop.time()
                if remaining <= 0:
                    break
                try:
                    reply = await asyncio.wait_for(queue.get(), remaining)
                except TimeoutError:
                    break
                last = reply.get("body") or {}
                if last.get("status") not in ("not_delivered", "offline"):
                    return last
            return last if last is not None else {"status": "timeout"}
        finally:
            self._pending.pop(req_id, None)

    async def publish(self, robot_id: str, msg: Body) -> None:
        await self._at_home(lambda: self._publish(robot_id, msg))

    async def _publish(self, robot_id: str, msg: Body) -> None:
        await self.start()
        await self._client.publish(self._live(robot_id), _pack(msg))

    async def subscribe(self, robot_id: str) -> Subscription:
        sub = Subscription(robot_id, self._unsubscribe)  # delivers on the caller's loop
        await self._at_home(lambda: self._add(sub))
        return sub

    async def _add(self, sub: Subscription) -> None:
        await self.start()
        group = self._subs.setdefault(sub.robot_id, set())
        first = not group
        group.add(sub)
        if first:
            await self._pubsub.subscribe(self._live(sub.robot_id))

    def _unsubscribe(self, sub: Subscription) -> None:
        home = self._home
        if home is not None and not home.is_closed():
            _call_soon(home, lambda: self._unsubscribe_here(sub))
        else:
            self._unsubscribe_here(sub)

    def _unsubscribe_here(self, sub: Subscription) -> None:
        group = self._subs.get(sub.robot_id)
        if group is None:
            return
        group.discard(sub)
        if not group:
            del self._subs[sub.robot_id]
            if self._pubsub is not None:
                self._spawn(self._unsub(self._live(sub.robot_id)))


def _safe_url(url: str) -> str:
    """The URL without its password (for logs)."""
    from urllib.parse import urlsplit, urlunsplit

    parts = urlsplit(url)
    if parts.password:
        netloc = parts.netloc.replace(f":{parts.password}@", ":***@")
        return urlunsplit(parts._replace(netloc=netloc))
    return url


def make_bus(redis_url: str | None) -> LiveBus:
    """:class:`RedisBus` when ``redis_url`` is set (``PNEUMARM_REDIS_URL``), else in-process."""
    return RedisBus(redis_url) if redis_url else InProcessBus()
