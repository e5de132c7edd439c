"""The proxy's drop-slow-viewer policy: a browser that stops reading (a stalled tab) is
disconnected with close 1013 once its bounded buffer is full, instead of frames piling up in
the console process. Real viser server and real upstream WebSocket; the browser side is a
stand-in whose sends never complete."""

from __future__ import annotations

import asyncio
from collections import Counter
from types import SimpleNamespace
from typing import Any

import pytest
import viser
from starlette.websockets import WebSocketState
from websockets.asyncio.client import connect
from websockets.typing import Subprotocol

from backend.viz.config import VizSettings
from backend.viz.proxy import _bridge
from backend.viz.wire import camera_message, encode_client_message

pytestmark = pytest.mark.timeout(60)


class StalledBrowser:
    """Sends one camera message, then reads nothing: every send (and the close) blocks."""

    def __init__(self) -> None:
        self.client_state = WebSocketState.CONNECTED
        self.app = SimpleNamespace(state=SimpleNamespace(db=None))
        self.sent = 0
        self.closed: tuple[int, str] | None = None
        self._first = True

    async def receive(self) -> dict[str, Any]:
        if self._first:
            self._first = False
            return {"type": "websocket.receive", "bytes": encode_client_message(camera_message())}
        await asyncio.Event().wait()
        raise AssertionError("unreachable")

    async def send_bytes(self, data: bytes) -> None:
        self.sent += 1
        await asyncio.Event().wait()  # the tab is stalled: the send never completes

    async def send_text(self, data: str) -> None:
        await self.send_bytes(data.encode())

    async def close(self, code: int = 1000, reason: str = "") -> None:
        self.closed = (code, reason)
        await asyncio.Event().wait()  # nor does the close frame go out: the proxy gives up


def test_a_stalled_viewer_is_disconnected_not_buffered() -> None:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    settings = VizSettings(viewer_queue_frames=8, recheck_s=3600)
    hub = SimpleNamespace(s=settings, blocked=Counter(), slow_viewers=0)
    rv = SimpleNamespace(robot=SimpleNamespace(serial="SLOW-1"))
    browser = StalledBrowser()

    async def main() -> None:
        upstream = await connect(
            f"ws://127.0.0.1:{server.get_port()}/",
            subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
            max_size=None,
            compression=None,
            ping_interval=None,
        )
        bridge = asyncio.create_task(_bridge(browser, upstream, hub, rv, None, "r"))  # type: ignore[arg-type]
        frame = server.scene.add_frame("/slow", show_axes=False)
        for k in range(400):  # one frame per flush: far more than the 8 the viewer may owe
            frame.position = (0.001 * k, 0.0, 0.0)
            server.flush()
            await asyncio.sleep(0.005)
            if bridge.done():
                break
        await asyncio.wait_for(bridge, 20)
        await upstream.close()

    try:
        asyncio.run(main())
    finally:
        server.stop()
    assert hub.slow_viewers == 1
    assert browser.closed is not None and browser.closed[0] == 1013
    assert browser.sent == 1  # the first send never finished; nothing else went out
