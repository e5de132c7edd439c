"""A minimal robot-link client speaking ``controller.protocol`` (for tests and benchmarks).

Not a controller: it handshakes, sends heartbeats, answers every ``Job`` / ``Command`` with an
``Ack`` (or an ``ErrorMsg`` for the types in ``refuse``), follows a toy copy of the
controller's state table and reports each new state with a ``StateMsg``, and sends telemetry
batches on request. Every message it receives is kept with its ``time.perf_counter_ns()``
receipt time (``received``), so a benchmark can time a command from the API call to its
arrival at the robot.

:class:`FakeRobot` is asyncio; :class:`SyncFakeRobot` drives one on a private event loop in a
thread for synchronous tests.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import threading
import time
from collections.abc import Coroutine, Sequence
from typing import Any, TypeVar

from controller.protocol import (
    PROTOCOL_VERSION,
    TELEMETRY_CHANNELS,
    Ack,
    Capabilities,
    Command,
    ErrorMsg,
    Heartbeat,
    Hello,
    Job,
    Message,
    SpoolStatus,
    StateMsg,
    TelemetryBatch,
    Welcome,
    decode,
    encode,
    pack_channels,
)

__all__ = ["FakeRobot", "SyncFakeRobot", "telemetry_batch"]

T = TypeVar("T")

_NEXT = {  # (state, command) -> state: the part of controller.runtime.states a console drives
    ("idle", "arm"): "armed",
    ("armed", "start"): "running",
    ("armed", "stop"): "idle",
    ("running", "pause"): "paused",
    ("running", "stop"): "idle",
    ("paused", "resume"): "running",
    ("paused", "stop"): "idle",
    ("holding", "rearm"): "armed",
    ("estopped", "rearm"): "armed",
}


def telemetry_batch(
    msg_id: int,
    session_id: str,
    seq_start: int,
    n: int,
    rate: float = 500.0,
    t0: float | None = None,
) -> TelemetryBatch:
    """A batch of ``n`` smooth samples from ``seq_start`` (t = seq / rate unless ``t0``)."""
    import math

    start = seq_start / rate if t0 is None else t0
    t = [start + i / rate for i in range(n)]
    cols: dict[str, Sequence[float]] = {"t": t}
    for k, name in enumerate(TELEMETRY_CHANNELS[1:]):
        if name.startswith("p_"):
            cols[name] = [2.0e5 + 1.0e4 * math.sin(x + k) for x in t]
        elif name in ("state", "safety"):
            cols[name] = [2.0 if name == "state" else 0.0] * n
        else:
            cols[name] = [0.3 * math.sin(0.5 * x + k) for x in t]
    return TelemetryBatch(
        id=msg_id, session_id=session_id, seq_start=seq_start, n=n, channels=pack_channels(cols)
    )


class FakeRobot:
    def __init__(
        self,
        url: str,
        token: str | None,
        robot_id: str,
        *,
        config_version: str = "pneumarm-2022",
        protocol_version: int = PROTOCOL_VERSION,
        refuse: Sequence[str] = (),
        auto_state: bool = True,
        spool: Sequence[SpoolStatus] = (),
        answer_delay: float = 0.0,
    ) -> None:
        self.url, self.token, self.robot_id = url, token, robot_id
        self.config_version, self.protocol_version = config_version, protocol_version
        self.refuse = set(refuse)
        self.auto_state = auto_state
        self.answer_delay = answer_delay  # seconds before each job/command is answered
        self.spool = tuple(spool)
        self.state = "idle"
        self.session_id: str | None = None
        self.ids = itertools.count(int(time.time() * 1000))
        # ids handed to another thread (SyncFakeRobot.next_id) before their message is sent:
        # the loop's own answers and heartbeats may take and send higher ids in between
        self.reserved: set[int] = set()
        # reserved id -> the id it went out with, so that answers to it can still be matched
        self.restamped: dict[int, int] = {}
        self._last_sent = -1
        self.received: list[tuple[int, Message]] = []
        self.welcome: Welcome | None = None
        self.queue: asyncio.Queue[Message] = asyncio.Queue()
        self.heartbeating = True
        self.heartbeats_received = 0
        self.answering = True
        self.close_code: int | None = None
        self.close_reason = ""
        self._ws: Any = None
        self._tasks: list[asyncio.Task[Any]] = []

    def next_id(self) -> int:
        return next(self.ids)

    async def connect(self, timeout: float = 10.0) -> Welcome | ErrorMsg:
        """Open the link and handshake; the Welcome, or the server's refusal."""
        from websockets.asyncio.client import connect

        headers = {"Authorization": f"Bearer {self.token}"} if self.token else {}
        self._ws = await asyncio.wait_for(
            connect(
                self.url,
                additional_headers=headers,
                max_size=None,
                open_timeout=timeout,
                ping_interval=None,
            ),
            timeout,
        )
        hello = Hello(
            id=self.next_id(),
            protocol_version=self.protocol_version,
            software_version="fake-0",
            robot_id=self.robot_id,
            robot_config_version=self.config_version,
            capabilities=Capabilities(
                hardware="sim",
                has_pressure_sensors=True,
                control_rate_hz=500.0,
                controllers=("paper-fuzzy",),
                modes=("passive",),
            ),
            spool=self.spool,
        )
        from websockets.exceptions import ConnectionClosed

        with contextlib.suppress(ConnectionClosed):  # a refusal may close before our hello
            await self._ws.send(encode(hello))
        try:
            first = decode(await asyncio.wait_for(self._ws.recv(), timeout))
        except ConnectionClosed:
            self.close_code, self.close_reason = self._ws.close_code, self._ws.close_reason or ""
            return ErrorMsg(id=0, code="rejected", message=f"closed: {self.close_reason}")
        if not isinstance(first, Welcome):
            await self._read_close()
            assert isinstance(first, ErrorMsg)
            return first
        self.welcome = first
        self._tasks = [asyncio.create_task(self._reader()), asyncio.create_task(self._beat())]
        await self.report()
        return first

    async def _read_close(self) -> None:
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self._ws.recv(), 2.0)
        self.close_code = self._ws.close_code
        self.close_reason = self._ws.close_reason or ""

    async def _beat(self) -> None:
        assert self.welcome is not None
        seq = itertools.count()
        while True:
            if self.heartbeating:
                with contextlib.suppress(Exception):
                    await self.send(
                        Heartbeat(id=self.next_id(), seq=next(seq), t_sent=time.monotonic())
                    )
            await asyncio.sleep(self.welcome.heartbeat_interval_s)

    async def _reader(self) -> None:
        try:
            async for frame in self._ws:
                now = time.perf_counter_ns()
                msg = decode(frame)
                if isinstance(msg, Heartbeat):
                    self.heartbeats_received += 1
                    continue
                self.received.append((now, msg))
                if self.answering and isinstance(msg, Job | Command):
                    await self._answer(msg)
                self.queue.put_nowait(msg)
        except Exception:
            pass
        finally:
            self.close_code = self._ws.close_code
            self.close_reason = self._ws.close_reason or ""

    async def _answer(self, msg: Job | Command) -> None:
        kind = "job" if isinstance(msg, Job) else msg.type
        if self.answer_delay > 0:  # a controller planning its job, a slow link
            await asyncio.sleep(self.answer_delay)
        if kind in self.refuse:
            await self.send(
                ErrorMsg(
                    id=self.next_id(),
                    code="rejected",
                    message=f"{kind} refused by the fake robot",
                    ref_id=msg.id,
                )
            )
            return
        await self.send(Ack(id=self.next_id(), ref_id=msg.id))
        if isinstance(msg, Job):
            self.session_id = msg.session_id
            return
        new = "estopped" if kind == "estop" else _NEXT.get((self.state, kind), self.state)
        if msg.session_id:
            self.session_id = msg.session_id
        if self.auto_state and new != self.state:
            self.state = new
            await self.report()

    async def report(self, state: str | None = None, alarms: Sequence[str] = ()) -> None:
        if state is not None:
            self.state = state
        await self.send(
            StateMsg(
                id=self.next_id(),
                state=self.state,
                session_id=self.session_id,
                t=time.monotonic(),
                alarms=tuple(alarms),
            )
        )

    async def send(self, msg: Message) -> None:
        """Send ``msg``. A message whose id was reserved on another thread and has since been
        overtaken by a higher one gets a fresh id here, on the loop, so the ids on the wire keep
        the order of sending as a real robot's do; any other id is sent as given (tests send
        out-of-order ids on purpose with explicit numbers). A re-stamped message sent again goes
        out with its first wire id, as a replay."""
        if msg.id in self.restamped:  # sent again (a replay): the same id as the first time
            msg = msg.model_copy(update={"id": self.restamped[msg.id]})
        elif msg.id in self.reserved:
            self.reserved.discard(msg.id)
            if msg.id <= self._last_sent:
                new = self.next_id()
                self.restamped[msg.id] = new
                msg = msg.model_copy(update={"id": new})
        self._last_sent = max(self._last_sent, msg.id)
        await self._ws.send(encode(msg))

    def wire_id(self, msg_id: int) -> int:
        """The id a message built with ``msg_id`` went out with (see :meth:`send`)."""
        return self.restamped.get(msg_id, msg_id)

    async def send_raw(self, data: bytes | str) -> None:
        await self._ws.send(data)

    async def recv(self, timeout: float = 5.0) -> Message:
        return await asyncio.wait_for(self.queue.get(), timeout)

    async def expect(self, kind: type[T], timeout: float = 5.0, **match: Any) -> T:
        """The next received message of type ``kind`` with the given attribute values; a
        ``ref_id`` names the message as built, whichever id :meth:`send` gave it on the wire."""
        if "ref_id" in match:
            match["ref_id"] = self.wire_id(match["ref_id"])
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        while True:
            msg = await self.recv(max(0.001, deadline - loop.time()))
            if isinstance(msg, kind) and all(getattr(msg, k) == v for k, v in match.items()):
                return msg

    async def wait_closed(self, timeout: float = 5.0) -> int | None:
        with contextlib.suppress(Exception):
            await asyncio.wait_for(self._ws.wait_closed(), timeout)
        self.close_code = self._ws.close_code
        self.close_reason = self._ws.close_reason or ""
        return self.close_code

    def go_silent(self) -> None:
        """Stop heartbeats and answers; the TCP connection stays open (a frozen process)."""
        self.heartbeating = False
        self.answering = False

    async def close(self) -> None:
        for t in self._tasks:
            t.cancel()
        if self._ws is not None:
            with contextlib.suppress(Exception):
                await self._ws.close()

    async def kill(self) -> None:
        """Drop the TCP connection without a closing handshake (like ``kill -9``)."""
        for t in self._tasks:
            t.cancel()
        if self._ws is not None:
            self._ws.transport.abort()


class SyncFakeRobot:
    """:class:`FakeRobot` for synchronous code: every coroutine method becomes blocking."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()

        async def _make() -> FakeRobot:
            return FakeRobot(*args, **kwargs)

        self.robot = self._run(_make())

    def _run(self, coro: Coroutine[Any, Any, T], timeout: float = 30.0) -> T:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def next_id(self) -> int:
        """A message id for a message built on this (the caller's) thread; :meth:`FakeRobot.send`
        re-stamps it if the loop has sent a higher id before this message goes out."""
        i = self.robot.next_id()
        self.robot.reserved.add(i)
        return i

    def __getattr__(self, name: str) -> Any:
        attr = getattr(self.robot, name)
        if asyncio.iscoroutinefunction(attr):
            return lambda *a, **k: self._run(attr(*a, **k))
        return attr

    def call_soon(self, fn: Any, *args: Any) -> None:
        self.loop.call_soon_threadsafe(fn, *args)

    def stop(self) -> None:
        with contextlib.suppress(Exception):
            self._run(self.robot.close(), 5.0)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5.0)
