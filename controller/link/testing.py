"""Stand-ins at the link's boundary, for tests and benchmarks: a fake console server, an agent
runner thread and message builders.

:class:`FakeServer` speaks controller.protocol like the console (backend/link) does.

It checks the robot token (``Authorization: Bearer``), answers Hello with Welcome, sends
heartbeats, stores every telemetry sample in a SQLite file (durable: it survives a restart or
a ``kill -9`` of the process) and acknowledges ``through_seq`` of the contiguous prefix AFTER
the commit, like the real server (backend/link/ingest.py). Tests drive it:

- in-process: :class:`ServerThread` runs a :class:`FakeServer` on its own event loop thread;
  ``call(build)`` sends a message to the connected robot and waits for its Ack / ErrorMsg;
  ``send_raw(data)`` sends arbitrary frames; ``heartbeating`` can be switched off;
- as a process (``python -m controller.link.testing --port P --store FILE``, for kill -9): a
  JSON control WebSocket on ``/control`` offers ``{"op": "call", "msg": {...}}``,
  ``{"op": "connected"}`` and ``{"op": "state"}``.

:class:`AgentThread` runs an :class:`~controller.link.agent.Agent` on its own event loop thread.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import itertools
import json
import sqlite3
import ssl
import threading
import time
import uuid
from collections.abc import Callable, Coroutine
from functools import partial
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from pydantic import TypeAdapter
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.exceptions import ConnectionClosed

from controller.link.agent import Agent
from controller.protocol import (
    PROTOCOL_VERSION,
    TELEMETRY_DTYPES,
    Ack,
    Command,
    ErrorMsg,
    Heartbeat,
    Hello,
    Job,
    Message,
    ProtocolError,
    StateMsg,
    TelemetryBatch,
    Welcome,
    decode,
    encode,
)

T = TypeVar("T")
ADAPTER: TypeAdapter[Message] = TypeAdapter(Message)
TOKEN = "rt_test_secret"
ROBOT = "R-TEST-1"


def _heartbeat(seq: int, msg_id: int) -> Heartbeat:
    return Heartbeat(id=msg_id, seq=seq, t_sent=time.monotonic())


def _from_dict(body: dict[str, Any], msg_id: int) -> Message:
    return ADAPTER.validate_python({**body, "id": msg_id})


class SampleStore:
    """(session, seq) -> (t, state, u0) in SQLite WAL, synchronous=FULL, INSERT OR IGNORE."""

    def __init__(self, path: Path | str) -> None:
        self.db = sqlite3.connect(str(path), check_same_thread=False, isolation_level=None)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=FULL")
        self.db.execute(
            "CREATE TABLE IF NOT EXISTS sample (session TEXT, seq INTEGER, t REAL, state REAL,"
            " u0 REAL, PRIMARY KEY (session, seq)) WITHOUT ROWID"
        )
        self.lock = threading.Lock()

    def store(self, b: TelemetryBatch) -> None:
        t = np.frombuffer(b.channels["t"], dtype=TELEMETRY_DTYPES["t"]).astype(float)
        st = np.frombuffer(b.channels["state"], dtype="<f4").astype(float)
        u0 = np.frombuffer(b.channels["u_sh_flex"], dtype="<f4").astype(float)
        rows = [
            (b.session_id, b.seq_start + i, float(t[i]), float(st[i]), float(u0[i]))
            for i in range(b.n)
        ]
        with self.lock:
            self.db.execute("BEGIN")
            self.db.executemany("INSERT OR IGNORE INTO sample VALUES (?, ?, ?, ?, ?)", rows)
            self.db.execute("COMMIT")

    def seqs(self, session: str) -> list[int]:
        with self.lock:
            rows = self.db.execute(
                "SELECT seq FROM sample WHERE session = ? ORDER BY seq", (session,)
            ).fetchall()
        return [int(r[0]) for r in rows]

    def through(self, session: str) -> int:
        """Last seq of the gap-free run from the session's first stored seq."""
        s = self.seqs(session)
        if not s:
            return -1
        arr = np.asarray(s)
        gaps = np.flatnonzero(np.diff(arr) != 1)
        return int(arr[gaps[0]] if gaps.size else arr[-1])

    def close(self) -> None:
        with self.lock:
            self.db.close()


class FakeServer:
    """See the module docstring."""

    def __init__(
        self,
        store: Path | str,
        token: str = TOKEN,
        robot_id: str = ROBOT,
        heartbeat_interval: float = 0.05,
        heartbeat_timeout: float = 0.2,
        protocol_version: int = PROTOCOL_VERSION,
    ) -> None:
        self.store = SampleStore(store)
        self.token, self.robot_id = token, robot_id
        self.hb_interval, self.hb_timeout = heartbeat_interval, heartbeat_timeout
        self.protocol_version = protocol_version
        self.ids = itertools.count(time.time_ns() // 1000)
        self.heartbeating = True
        self.acking = True
        self.received: list[Message] = []
        self.errors: list[ErrorMsg] = []
        self.states: list[StateMsg] = []
        self.hellos: list[Hello] = []
        self.batches = 0
        self.batch_log: list[tuple[str, int, int]] = []  # (session, seq_start, n) as received
        self.robot: ServerConnection | None = None
        self.port = 0
        self._server: Server | None = None
        self._tls: ssl.SSLContext | None = None
        self._pending: dict[int, asyncio.Future[Message]] = {}
        self._send_lock: asyncio.Lock | None = None
        self.connected = asyncio.Event()

    # ------------------------------------------------------------------ lifecycle

    async def start(self, port: int = 0, tls: ssl.SSLContext | None = None) -> None:
        """Listen on 127.0.0.1 (``tls``: wss:// with that server context)."""
        self._send_lock = asyncio.Lock()
        self._tls = tls
        self._server = await serve(
            self._handler, "127.0.0.1", port, max_size=None, ping_interval=None,
            compression=None, ssl=tls,
        )  # fmt: skip
        self.port = port or self._server.sockets[0].getsockname()[1]

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self._server.wait_closed(), 3)
            self._server = None

    async def crash(self) -> None:
        """Like kill -9: listening socket closed, connections aborted without a close frame."""
        if self._server is not None:
            for conn in list(self._server.connections):
                conn.transport.abort()
            self._server.close()
            self._server = None
        self.robot = None

    @property
    def url(self) -> str:
        if self._tls is not None:
            return f"wss://localhost:{self.port}/api/v1/robots/link"
        return f"ws://127.0.0.1:{self.port}/api/v1/robots/link"

    # ------------------------------------------------------------------ the robot's link

    async def _handler(self, ws: ServerConnection) -> None:
        if ws.request is not None and ws.request.path == "/control":
            await self._control(ws)
            return
        auth = ws.request.headers.get("Authorization", "") if ws.request else ""
        if auth != f"Bearer {self.token}":
            await ws.send(encode(ErrorMsg(id=1, code="unauthenticated", message="bad token")))
            await ws.close(4401, "unauthenticated")
            return
        try:
            hello = decode(await asyncio.wait_for(ws.recv(), 5))  # type: ignore[arg-type]
        except (ConnectionClosed, TimeoutError, ProtocolError):
            return
        if not isinstance(hello, Hello) or hello.robot_id != self.robot_id:
            await ws.send(encode(ErrorMsg(id=1, code="unauthenticated", message="wrong robot")))
            await ws.close(4403, "wrong robot")
            return
        self.hellos.append(hello)
        await ws.send(encode(Welcome(
            id=next(self.ids), protocol_version=self.protocol_version, server_version="fake",
            heartbeat_interval_s=self.hb_interval, heartbeat_timeout_s=self.hb_timeout,
        )))  # fmt: skip
        self.robot = ws
        self.connected.set()
        beat = asyncio.create_task(self._beat(ws))
        try:
            async for frame in ws:
                if not isinstance(frame, bytes):
                    continue
                try:
                    msg = decode(frame)
                except ProtocolError:
                    continue
                await self._on(ws, msg)
        except ConnectionClosed:
            pass
        finally:
            beat.cancel()
            if self.robot is ws:
                self.robot = None
                self.connected.clear()

    async def _on(self, ws: ServerConnection, msg: Message) -> None:
        if isinstance(msg, TelemetryBatch):
            self.batches += 1
            self.batch_log.append((msg.session_id, msg.seq_start, msg.n))
            await asyncio.to_thread(self.store.store, msg)
            if self.acking:
                through = await asyncio.to_thread(self.store.through, msg.session_id)
                await self.send(lambda i: Ack(id=i, ref_id=msg.id, session_id=msg.session_id,
                                              through_seq=through))  # fmt: skip
            return
        if isinstance(msg, Heartbeat):
            return
        self.received.append(msg)
        if isinstance(msg, StateMsg):
            self.states.append(msg)
        if isinstance(msg, Ack | ErrorMsg):
            if isinstance(msg, ErrorMsg):
                self.errors.append(msg)
            fut = self._pending.get(msg.ref_id) if msg.ref_id is not None else None
            if fut is not None and not fut.done():
                fut.set_result(msg)

    async def _beat(self, ws: ServerConnection) -> None:
        for seq in itertools.count():
            if self.heartbeating:
                with contextlib.suppress(Exception):
                    await self.send(partial(_heartbeat, seq))
            await asyncio.sleep(self.hb_interval)

    async def send(self, build: Callable[[int], Message]) -> int:
        ws = self.robot
        if ws is None:
            raise ConnectionError("no robot connected")
        assert self._send_lock is not None
        async with self._send_lock:
            i = next(self.ids)
            await ws.send(encode(build(i)))
        return i

    async def send_raw(self, data: bytes | str) -> None:
        ws = self.robot
        if ws is None:
            raise ConnectionError("no robot connected")
        assert self._send_lock is not None
        async with self._send_lock:
            await ws.send(data)

    async def call(self, build: Callable[[int], Message], timeout: float = 10.0) -> Message:
        """Send ``build(id)`` and wait for the robot's Ack / ErrorMsg naming that id."""
        ws = self.robot
        if ws is None:
            raise ConnectionError("no robot connected")
        assert self._send_lock is not None
        loop = asyncio.get_running_loop()
        async with self._send_lock:
            i = next(self.ids)
            fut: asyncio.Future[Message] = loop.create_future()
            self._pending[i] = fut
            await ws.send(encode(build(i)))
        try:
            return await asyncio.wait_for(fut, timeout)
        finally:
            self._pending.pop(i, None)

    # ------------------------------------------------------------------ control (subprocess)

    async def _control(self, ws: ServerConnection) -> None:
        async for frame in ws:
            req = json.loads(frame)
            op = req.get("op")
            out: dict[str, Any]
            try:
                if op == "call":
                    body = req["msg"]
                    ans = await self.call(partial(_from_dict, body))
                    out = {"type": ans.type, "message": getattr(ans, "message", "")}
                elif op == "connected":
                    out = {"connected": self.robot is not None}
                elif op == "state":
                    st = self.states[-1] if self.states else None
                    out = {"state": st.state if st else None}
                else:
                    out = {"error": f"unknown op {op}"}
            except Exception as exc:
                out = {"error": f"{type(exc).__name__}: {exc}"}
            await ws.send(json.dumps(out))


class ServerThread:
    """A FakeServer on a private event loop thread, for synchronous tests."""

    def __init__(self, store: Path | str, **kw: Any) -> None:
        self.loop = asyncio.new_event_loop()
        self.thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self.thread.start()
        self.kw = kw
        self.server = self.run(self._make(store))

    async def _make(self, store: Path | str) -> FakeServer:
        return FakeServer(store, **self.kw)

    def run(self, coro: Coroutine[Any, Any, T], timeout: float = 30.0) -> T:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(timeout)

    def start(self, port: int = 0, tls: ssl.SSLContext | None = None) -> int:
        self.run(self.server.start(port, tls))
        return self.server.port

    def call(self, build: Callable[[int], Message], timeout: float = 10.0) -> Message:
        return self.run(self.server.call(build, timeout), timeout + 5)

    def send(self, build: Callable[[int], Message]) -> int:
        return self.run(self.server.send(build))

    def send_raw(self, data: bytes | str) -> None:
        self.run(self.server.send_raw(data))

    def crash(self) -> None:
        self.run(self.server.crash())

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.run(self.server.stop(), 5)
        self.loop.call_soon_threadsafe(self.loop.stop)
        self.thread.join(5)
        self.server.store.close()


class AgentThread:
    """An Agent running on its own event loop thread (``code``: its exit code)."""

    def __init__(self, agent: Agent) -> None:
        self.agent = agent
        self.code: int | None = None
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._main, name="agent", daemon=True)

    def _main(self) -> None:
        try:
            self.code = asyncio.run(self.agent.run())
        except BaseException as exc:  # reported to the test by stop()
            self.error = exc

    def start(self) -> AgentThread:
        self.thread.start()
        return self

    def stop(self, timeout: float = 10.0) -> int | None:
        self.agent.request_stop()
        self.thread.join(timeout)
        if self.error is not None:
            raise self.error
        return self.code


def job_message(
    msg_id: int,
    job_id: str,
    session_id: str,
    trajectory: dict[str, Any],
    envelope: dict[str, float],
    *,
    controller: str = "pid",
    mode: str = "passive",
    issued_at: float | None = None,
    ttl: float = 300.0,
    patient: dict[str, float] | None = None,
) -> Job:
    """A protocol Job (SI units), issued now unless ``issued_at``."""
    now = time.time() if issued_at is None else issued_at
    return Job.model_validate(
        {
            "id": msg_id, "job_id": job_id, "session_id": session_id, "trajectory": trajectory,
            "timing": dict(trajectory.get("timing") or {}), "mode": mode,
            "controller": controller, "envelope": envelope, "patient": patient,
            "issued_at": now, "expires_at": now + ttl,
        }
    )  # fmt: skip


def command_message(
    msg_id: int,
    kind: str,
    session_id: str | None = None,
    *,
    command_id: str | None = None,
    issued_at: float | None = None,
) -> Command:
    """A protocol Command of ``kind`` (arm, start, ..., estop), issued now unless told."""
    return Command.model_validate(
        {
            "id": msg_id, "type": kind, "command_id": command_id or uuid.uuid4().hex,
            "session_id": session_id,
            "issued_at": time.time() if issued_at is None else issued_at,
        }
    )  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--store", required=True)
    ap.add_argument("--heartbeat-interval", type=float, default=0.05)
    args = ap.parse_args()

    async def amain() -> None:
        srv = FakeServer(args.store, heartbeat_interval=args.heartbeat_interval)
        await srv.start(args.port)
        print(f"listening {srv.port}", flush=True)
        await asyncio.Event().wait()

    asyncio.run(amain())


if __name__ == "__main__":
    main()
