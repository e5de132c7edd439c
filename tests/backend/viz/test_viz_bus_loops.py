"""The 3D view subscribes to the live bus from its own loop thread while the link publishes on
the app's loop: both buses deliver there, the Redis bus keeps its connections on its home loop
(a status request from the view's loop is answered), and closing the subscription unsubscribes."""

from __future__ import annotations

import asyncio
import os
import threading
from collections.abc import Iterator
from typing import Any

import pytest

from backend.live.bus import InProcessBus, LiveBus, RedisBus

pytestmark = pytest.mark.timeout(60)


@pytest.fixture
def other_loop() -> Iterator[asyncio.AbstractEventLoop]:
    loop = asyncio.new_event_loop()
    t = threading.Thread(target=loop.run_forever, daemon=True)
    t.start()
    yield loop
    loop.call_soon_threadsafe(loop.stop)
    t.join(5)
    loop.close()


def _buses() -> list[Any]:
    out: list[Any] = [pytest.param("inprocess", id="inprocess")]
    url = os.environ.get("PNEUMARM_TEST_REDIS_URL")
    out.append(
        pytest.param(
            url,
            id="redis",
            marks=pytest.mark.skipif(not url, reason="PNEUMARM_TEST_REDIS_URL is not set"),
        )
    )
    return out


@pytest.mark.parametrize("kind", _buses())
def test_subscription_from_another_loop(kind: str, other_loop: asyncio.AbstractEventLoop) -> None:
    robot = f"robot-{os.getpid()}-{threading.get_ident()}"

    async def main() -> None:
        bus: LiveBus = InProcessBus() if kind == "inprocess" else RedisBus(kind)
        await bus.start()

        async def handler(body: dict[str, Any]) -> dict[str, Any]:
            return {"status": "acked", "loop": id(asyncio.get_running_loop())}

        await bus.hold_robot(robot, handler, lambda: None)
        home = id(asyncio.get_running_loop())

        async def on_view_loop() -> tuple[Any, dict[str, Any] | None]:
            sub = await bus.subscribe(robot)
            answer = await bus.request(robot, {"op": "status"}, 5.0)
            return sub, answer

        sub, answer = await asyncio.wrap_future(
            asyncio.run_coroutine_threadsafe(on_view_loop(), other_loop)
        )
        assert sub.loop is other_loop  # delivers on the view's loop
        assert answer == {"status": "acked", "loop": home}  # the holder answered on its loop
        await asyncio.sleep(0.1)  # the Redis subscription is live
        await bus.publish(robot, {"type": "telemetry", "k": 1})

        async def first() -> dict[str, Any]:
            return await sub.get(5.0)

        got = await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(first(), other_loop))
        assert got == {"type": "telemetry", "k": 1}
        other_loop.call_soon_threadsafe(sub.close)
        await asyncio.sleep(0.2)
        assert robot not in bus._subs  # type: ignore[attr-defined]
        await bus.close()

    asyncio.run(main())
