"""The live bus: the same behaviour from InProcessBus and RedisBus (real Redis, skipped only
when PNEUMARM_TEST_REDIS_URL is absent): command routing with answers, offline = no holder,
takeover, live fan-out to several viewers, slow viewers drop the oldest; InProcessBus across
event loops."""

from __future__ import annotations

import asyncio
import os
import threading
from collections.abc import Awaitable, Callable
from typing import Any

import pytest

from backend.live.bus import InProcessBus, LiveBus, RedisBus

pytestmark = pytest.mark.timeout(60)
REDIS_ENV = "PNEUMARM_TEST_REDIS_URL"


def _buses(kind: str) -> tuple[LiveBus, LiveBus]:
    if kind == "inprocess":
        bus = InProcessBus()
        return bus, bus
    url = os.environ.get(REDIS_ENV)
    if not url:
        pytest.skip(f"{REDIS_ENV} is not set")
    return RedisBus(url), RedisBus(url)  # two "processes"


KINDS = ["inprocess", pytest.param("redis", marks=pytest.mark.redis)]


def _run(kind: str, body: Callable[[LiveBus, LiveBus], Awaitable[None]]) -> None:
    async def main() -> None:
        a, b = _buses(kind)
        await a.start()
        await b.start()
        try:
            await body(a, b)
        finally:
            await a.close()
            if b is not a:
                await b.close()

    asyncio.run(main())


@pytest.mark.parametrize("kind", KINDS)
def test_command_routing_and_offline(kind: str) -> None:
    async def body(holder: LiveBus, caller: LiveBus) -> None:
        rid = f"robot-{kind}-1"
        assert await caller.request(rid, {"op": "status"}, 1.0) is None  # nobody holds it
        seen: list[dict[str, Any]] = []

        async def handler(req: dict[str, Any]) -> dict[str, Any]:
            seen.append(req)
            return {"status": "acked", "echo": req["n"]}

        lease = await holder.hold_robot(rid, handler, lambda: None)
        assert holder.is_held_here(rid)
        for n in range(5):
            assert await caller.request(rid, {"n": n}, 2.0) == {"status": "acked", "echo": n}
        assert [r["n"] for r in seen] == list(range(5))

        async def slow(req: dict[str, Any]) -> dict[str, Any]:
            await asyncio.sleep(5)
            return {}

        await holder.release(lease)
        assert await caller.request(rid, {"n": 9}, 1.0) is None
        await holder.hold_robot(rid, slow, lambda: None)
        assert await caller.request(rid, {"n": 10}, 0.2) == {"status": "timeout"}

    _run(kind, body)


@pytest.mark.parametrize("kind", KINDS)
def test_takeover(kind: str) -> None:
    async def body(p1: LiveBus, p2: LiveBus) -> None:
        rid = f"robot-{kind}-take"
        taken = asyncio.Event()

        async def old(req: dict[str, Any]) -> dict[str, Any]:
            return {"status": "acked", "who": "old"}

        async def new(req: dict[str, Any]) -> dict[str, Any]:
            return {"status": "acked", "who": "new"}

        await p1.hold_robot(rid, old, taken.set)
        await p2.hold_robot(rid, new, lambda: None)
        await asyncio.wait_for(taken.wait(), 3)
        assert not p1.is_held_here(rid) or p1 is p2
        for bus in (p1, p2):
            assert (await bus.request(rid, {}, 2.0) or {})["who"] == "new"

    _run(kind, body)


@pytest.mark.parametrize("kind", KINDS)
def test_fan_out_and_slow_viewer(kind: str) -> None:
    async def body(pub: LiveBus, viewers: LiveBus) -> None:
        rid = f"robot-{kind}-live"
        s1 = await viewers.subscribe(rid)
        s2 = await pub.subscribe(rid)
        other = await viewers.subscribe(rid + "-other")
        await asyncio.sleep(0.05)
        for i in range(3):
            await pub.publish(rid, {"type": "state", "i": i, "blob": b"\x00\x01"})
        for sub in (s1, s2):
            got = [await sub.get(2.0) for _ in range(3)]
            assert [m["i"] for m in got] == [0, 1, 2]
        assert other.queue.empty()
        s1.close()
        # a slow viewer keeps the newest messages only
        for i in range(300):
            await pub.publish(rid, {"i": i})
        await asyncio.sleep(0.2)
        assert s2.queue.qsize() == 256 and s2.dropped == 300 - 256
        assert (await s2.get(1.0))["i"] == 300 - 256

    _run(kind, body)


def test_inprocess_bus_across_event_loops() -> None:
    """A handler on loop A answers a request made on loop B (a worker thread's portal)."""
    bus = InProcessBus()
    ready = threading.Event()
    loop_a = asyncio.new_event_loop()
    threading.Thread(target=loop_a.run_forever, daemon=True).start()

    async def hold() -> None:
        async def handler(req: dict[str, Any]) -> dict[str, Any]:
            assert asyncio.get_running_loop() is loop_a
            return {"status": "acked"}

        await bus.hold_robot("r", handler, lambda: None)
        ready.set()

    asyncio.run_coroutine_threadsafe(hold(), loop_a).result(5)
    assert ready.wait(5)

    async def on_b() -> None:
        assert await bus.request("r", {}, 2.0) == {"status": "acked"}
        sub = await bus.subscribe("r")
        asyncio.run_coroutine_threadsafe(bus.publish("r", {"x": 1}), loop_a).result(5)
        assert (await sub.get(2.0)) == {"x": 1}

    asyncio.run(on_b())
    loop_a.call_soon_threadsafe(loop_a.stop)
