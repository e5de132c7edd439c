"""A TCP proxy the test controls: forward, or cut the network (bytes dropped both ways, new
connections accepted but never forwarded: what a pulled cable looks like to both ends), then
restore (connections that lived through a cut are reset: their streams lost bytes)."""

from __future__ import annotations

import asyncio
import contextlib
import threading
from typing import Any


class TcpProxy:
    def __init__(self, target_port: int, target_host: str = "127.0.0.1") -> None:
        self.target = (target_host, target_port)
        self.cut = False
        self.port = 0
        self._server: asyncio.base_events.Server | None = None
        self._conns: list[tuple[asyncio.StreamWriter, asyncio.StreamWriter | None, bool]] = []
        self.loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self.loop.run_forever, daemon=True)
        self._thread.start()
        self._run(self._start())

    def _run(self, coro: Any) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self.loop).result(10)

    async def _start(self) -> None:
        self._server = await asyncio.start_server(self._client, "127.0.0.1", 0)
        self.port = self._server.sockets[0].getsockname()[1]

    async def _client(self, r: asyncio.StreamReader, w: asyncio.StreamWriter) -> None:
        entry: list[Any] = [w, None, self.cut]
        self._conns.append(entry)  # type: ignore[arg-type]
        while self.cut:  # a cut network: the SYN got through to us, nothing else does
            await asyncio.sleep(0.05)
            if w.is_closing():
                return
        if entry[2]:
            w.transport.abort()
            return
        try:
            ur, uw = await asyncio.open_connection(*self.target)
        except OSError:
            w.transport.abort()
            return
        entry[1] = uw

        async def pipe(src: asyncio.StreamReader, dst: asyncio.StreamWriter) -> None:
            with contextlib.suppress(Exception):
                while True:
                    data = await src.read(65536)
                    if not data:
                        break
                    if self.cut:
                        entry[2] = True  # bytes lost: this stream is dead
                        continue
                    dst.write(data)
                    await dst.drain()
            with contextlib.suppress(Exception):
                dst.close()

        await asyncio.gather(pipe(r, uw), pipe(ur, w))

    def set_cut(self, cut: bool) -> None:
        def apply() -> None:
            self.cut = cut
            if not cut:
                for entry in list(self._conns):
                    if entry[2]:
                        for wr in entry[:2]:
                            if wr is not None:
                                wr.transport.abort()
                        self._conns.remove(entry)
            else:
                for entry in self._conns:
                    entry[2] = True

        self.loop.call_soon_threadsafe(apply)

    def close(self) -> None:
        async def stop() -> None:
            if self._server is not None:
                self._server.close()
            for entry in self._conns:
                for wr in entry[:2]:
                    if wr is not None:
                        wr.transport.abort()

        with contextlib.suppress(Exception):
            self._run(stop())
        self.loop.call_soon_threadsafe(self.loop.stop)
        self._thread.join(5)
