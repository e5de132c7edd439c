"""The Viser servers of the console process: one per robot, bound to 127.0.0.1 on an
OS-assigned port (``port=0``, read back with ``get_port()``: viser silently moves to the next
port on a conflict, so a requested port is never trusted). Browsers never reach these ports:
:mod:`backend.viz.proxy` bridges the console's authenticated WebSocket to them.

Design (docs/viz.md): one server per robot rather than one server with per-robot scenes. A
viser page shows one scene; with a server per robot the shared ``server.scene`` IS the robot's
scene, so every viewer of the robot sees the same state and a viewer joining mid-session gets
the current state at once from viser's persistent replay buffer, with no per-client rebuild
and no private API to learn which robot a client wants. Cost: one thread and one loopback
socket per robot with viewers; servers start on the first viewer (or preview / replay) and
stop ``idle_stop_s`` after the last viewer left.

Loops: every robot's feed and player run as tasks on the hub's OWN loop, in a daemon thread
(``viz-loop``), never on the app's loop: that loop also serves the robots' links (heartbeats,
telemetry, e-stops), and the scene work (poses, trail, session loading, a new robot's server
and scene) must not delay it. The app's loop only forwards bus messages (``call_soon_threadsafe``
into the hub's loop) and bridges viewer sockets (:mod:`backend.viz.proxy`). Viser runs each
server on its own thread and loop as it does by default. Viser's setters are thread-safe, so
GUI callbacks (viser's thread pool) and REST handlers (worker threads) may touch the scene too.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
import time
from collections import Counter
from collections.abc import Coroutine
from typing import Any, TypeVar

import viser
from websockets.typing import Subprotocol

from backend.core.db import Database
from backend.core.errors import ServiceUnavailableError
from backend.live.bus import LiveBus
from backend.viz.config import VizSettings
from backend.viz.data import RobotRef, robot_model, session_context
from backend.viz.feed import LiveFeed
from backend.viz.playback import Player
from backend.viz.scene import ArmScene, PatientArm
from controller.model import units

__all__ = ["RobotViz", "VizHub", "get_viz", "prewarm"]

log = logging.getLogger("pneumarm.viz")
T = TypeVar("T")
STATUS_TIMEOUT_S = 2.0


_WARM = threading.Lock()
_warmed = False


def prewarm(settings: VizSettings) -> float | None:
    """Pay the 3D view's one-off first-use costs once per process, at start-up, before any
    robot link is connected (the router's lifespan), instead of on the first viewer during a
    session: lazy imports and caches behind the first viser server (31 ms against 3 ms for the
    next one, measured alone), scene build, viewer connection and feed tick. Best effort (a
    failure is logged); returns the seconds spent, None when already done."""
    global _warmed
    with _WARM:
        if _warmed:
            return None
        _warmed = True
        t0 = time.perf_counter()
        try:
            _warm_up(settings)
        except Exception as exc:  # the view still works, only colder
            log.warning("viz: warm-up failed: %s", exc)
        return time.perf_counter() - t0


def _warm_up(settings: VizSettings) -> None:
    from websockets.sync.client import connect as sync_connect

    from backend.viz.wire import camera_message, encode_client_message, live_telemetry
    from controller.model.params import DEFAULT_ROBOT_FILE

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        scene = ArmScene(server, robot_model(DEFAULT_ROBOT_FILE.stem), title="warm-up")
        scene.build(units.deg(settings.workspace_step_deg))
        with server.gui.add_folder("warm-up", expand_by_default=False):
            server.gui.add_checkbox("warm-up", initial_value=True)
        feed = LiveFeed(scene, settings)
        msg = live_telemetry("warm-up", "warm-up", [0, 1], [0.0, 0.02], [(0.1, 0.2), (0.2, 0.3)])
        with sync_connect(
            f"ws://127.0.0.1:{server.get_port()}/",
            subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
            max_size=None,
            compression=None,
            open_timeout=5,
        ) as ws:
            ws.send(encode_client_message(camera_message()))
            ws.recv(timeout=5)
            now = time.monotonic()
            feed.handle(msg, now)
            feed.tick(now)
            ws.recv(timeout=5)
    finally:
        server.stop()


class RobotViz:
    """One robot's viser server, scene, live feed and player (create with :meth:`start`)."""

    def __init__(
        self, robot: RobotRef, database: Database, bus: LiveBus, settings: VizSettings
    ) -> None:
        self.robot, self.database, self.bus, self.s = robot, database, bus, settings
        self.model = robot_model(robot.config_version)
        self.server: viser.ViserServer
        self.scene: ArmScene
        self.feed: LiveFeed
        self.player: Player
        self.viewers = 0
        self.last_active = time.monotonic()
        self.manual_patient = False  # a patient set through the API wins over the session's
        self.layer_boxes: dict[str, Any] = {}  # GUI checkboxes by scene layer
        self._tasks: list[asyncio.Task[Any]] = []
        self._sub: Any = None
        self._stopped = False

    @property
    def port(self) -> int:
        """The loopback port of this robot's viser server (never shown to browsers)."""
        return int(self.server.get_port())

    def _make(self) -> None:
        server = viser.ViserServer(host="127.0.0.1", port=0, label=self.robot.label, verbose=False)
        if server.get_host() != "127.0.0.1":  # pragma: no cover - viser honours host
            server.stop()
            raise RuntimeError("viser bound to a non-loopback host")
        self.server = server
        scene = ArmScene(server, self.model, title=self.robot.label)
        scene.build(units.deg(self.s.workspace_step_deg))
        self.scene = scene
        self._panel()

    def _panel(self) -> None:
        g = self.server.gui
        g.set_panel_label(self.robot.label)
        g.add_markdown(
            f"**{self.robot.label}** · links {units.to_mm(self.model.l1):.0f} +"
            f" {units.to_mm(self.model.l2):.0f} mm"
        )
        self.scene.panel = g.add_markdown("")
        self.scene.refresh_panel()
        with g.add_folder("Layers", expand_by_default=False):
            for layer, label in (
                ("workspace", "Reachable workspace"),
                ("rom", "Patient ROM"),
                ("limits", "Joint limits"),
                ("session", "Session (path, target, trail)"),
                ("patient", "Patient's arm"),
            ):
                box = g.add_checkbox(label, initial_value=True)
                self.layer_boxes[layer] = box

                def toggle(event: Any, layer: str = layer, box: Any = box) -> None:
                    self.scene.set_layer(layer, bool(box.value))

                box.on_update(toggle)

    async def start(self) -> None:
        """Start the server (in a worker thread: viser blocks until bound), the feed and the
        player on the running loop, and ask the robot's link for its state."""
        await asyncio.to_thread(self._make)
        self.feed = LiveFeed(self.scene, self.s, on_session=self._on_session)
        self.player = Player(self.scene, self.s)
        self._sub = await self.bus.subscribe(self.robot.key)
        self._tasks = [
            asyncio.create_task(self.feed.run(self._sub), name=f"viz-feed-{self.robot.key}"),
            asyncio.create_task(self.player.run(), name=f"viz-player-{self.robot.key}"),
            asyncio.create_task(self._initial_status(), name=f"viz-status-{self.robot.key}"),
        ]
        log.info("viz: robot %s on 127.0.0.1:%d", self.robot.serial, self.port)

    async def _initial_status(self) -> None:
        try:
            answer = await self.bus.request(self.robot.key, {"op": "status"}, STATUS_TIMEOUT_S)
        except Exception as exc:  # the view still works; the next state report fixes it
            log.warning("viz: status of %s failed: %s", self.robot.serial, type(exc).__name__)
            return
        now = time.monotonic()
        if answer is None or answer.get("status") != "acked":
            self.feed.handle({"type": "link", "online": False}, now)
            return
        self.feed.handle(
            {"type": "state", "state": answer.get("state"), "session_id": answer.get("session_id")},
            now,
        )

    def _on_session(self, session_id: str | None) -> None:
        if session_id is None or self._stopped:
            return
        task = asyncio.get_running_loop().create_task(self._load_session(session_id))
        self._tasks = [t for t in self._tasks if not t.done()] + [task]

    async def _load_session(self, session_id: str) -> None:
        try:
            ctx = await asyncio.to_thread(
                session_context, self.database, self.robot.clinic_id, session_id, self.model
            )
        except Exception:
            log.exception("viz: session %s context failed", session_id)
            return
        if ctx is None or self.feed.session_id != session_id:
            return
        with self.server.atomic():
            if not self.manual_patient:
                self.scene.set_patient(ctx.patient)
            self.scene.set_reference(ctx.reference)
        self.server.flush()

    def set_patient(self, patient: PatientArm | None) -> None:
        """A patient chosen in the console (None: back to the session's patient)."""
        self.manual_patient = patient is not None
        with self.server.atomic():
            self.scene.set_patient(patient)
        self.server.flush()

    def idle_for(self, now: float) -> float:
        """Seconds without viewers or playback (0 while watched or playing)."""
        if self.viewers > 0 or self.player.playing:
            self.last_active = now
            return 0.0
        return now - self.last_active

    async def stop(self) -> None:
        self._stopped = True
        for t in self._tasks:
            t.cancel()
        for t in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
        if self._sub is not None:
            self._sub.close()
        await asyncio.to_thread(self.server.stop)


class VizHub:
    """The robots' servers of this process (see the module doc)."""

    def __init__(self, database: Database, bus: LiveBus, settings: VizSettings) -> None:
        self.database, self.bus, self.s = database, bus, settings
        self.loop: asyncio.AbstractEventLoop | None = None
        self._robots: dict[str, RobotViz] = {}
        self._locks: dict[str, asyncio.Lock] = {}
        self._thread: threading.Thread | None = None
        self._guard = threading.Lock()
        self.blocked: Counter[str] = Counter()  # client messages the proxy dropped, by type
        self.slow_viewers = 0  # viewers disconnected by the proxy for not keeping up
        self._reaper: Any = None

    # --- loops ------------------------------------------------------------------------------

    def start(self) -> None:
        """Start the hub's loop thread and its idle reaper (the router's lifespan; call
        :func:`prewarm` before it)."""
        loop = self._hub_loop()
        with self._guard:
            if self._reaper is None or self._reaper.done():
                self._reaper = asyncio.run_coroutine_threadsafe(self.run_reaper(), loop)

    def _hub_loop(self) -> asyncio.AbstractEventLoop:
        with self._guard:
            if self.loop is None or self.loop.is_closed():
                loop = asyncio.new_event_loop()
                self._thread = threading.Thread(
                    target=loop.run_forever, name="viz-loop", daemon=True
                )
                self._thread.start()
                self.loop = loop
            return self.loop

    async def _on_hub(self, coro: Coroutine[Any, Any, T]) -> T:
        loop = self._hub_loop()
        if asyncio.get_running_loop() is loop:
            return await coro
        return await asyncio.wrap_future(asyncio.run_coroutine_threadsafe(coro, loop))

    def _on_hub_sync(self, coro: Coroutine[Any, Any, T], timeout: float = 30.0) -> T:
        loop = self._hub_loop()
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            coro.close()
            raise RuntimeError("blocking viz call on the hub's own loop")
        return asyncio.run_coroutine_threadsafe(coro, loop).result(timeout)

    # --- robots -----------------------------------------------------------------------------

    def get(self, robot_id: str) -> RobotViz | None:
        return self._robots.get(str(robot_id))

    def robots(self) -> list[RobotViz]:
        return list(self._robots.values())

    async def ensure(self, robot: RobotRef) -> RobotViz:
        """The robot's running view (started on first use)."""
        return await self._on_hub(self._ensure(robot))

    def ensure_sync(self, robot: RobotRef) -> RobotViz:
        """:meth:`ensure` for synchronous callers (worker threads, not the hub's loop)."""
        return self._on_hub_sync(self._ensure(robot))

    async def _ensure(self, robot: RobotRef) -> RobotViz:
        key = robot.key
        rv = self._robots.get(key)
        if rv is not None:
            return rv
        lock = self._locks.setdefault(key, asyncio.Lock())
        async with lock:
            rv = self._robots.get(key)
            if rv is not None:
                return rv
            if len(self._robots) >= self.s.max_servers:
                await self._reap(time.monotonic(), force=True)
            if len(self._robots) >= self.s.max_servers:
                raise ServiceUnavailableError(
                    f"too many robots are being viewed on this server (max {self.s.max_servers})"
                )
            rv = RobotViz(robot, self.database, self.bus, self.s)
            await rv.start()
            self._robots[key] = rv
            return rv

    def joined(self, rv: RobotViz) -> None:
        rv.viewers += 1
        rv.last_active = time.monotonic()

    def left(self, rv: RobotViz) -> None:
        rv.viewers = max(0, rv.viewers - 1)
        rv.last_active = time.monotonic()

    async def _reap(self, now: float, force: bool = False) -> int:
        """Stop the servers idle for ``idle_stop_s`` (with ``force``, the longest idle one)."""
        idle = [(rv.idle_for(now), key, rv) for key, rv in self._robots.items()]
        victims = [(i, k, rv) for i, k, rv in idle if i >= self.s.idle_stop_s]
        if force and not victims:
            victims = sorted((x for x in idle if x[0] > 0), key=lambda x: x[0])[-1:]
        for _, key, rv in victims:
            self._robots.pop(key, None)
            await rv.stop()
            log.info("viz: robot %s server stopped (idle)", rv.robot.serial)
        return len(victims)

    async def reap(self) -> int:
        return await self._on_hub(self._reap(time.monotonic()))

    async def run_reaper(self) -> None:
        period = max(1.0, min(30.0, self.s.idle_stop_s / 4))
        while True:
            await asyncio.sleep(period)
            try:
                await self._reap(time.monotonic())
            except Exception:
                log.exception("viz: reaper failed")

    async def close(self) -> None:
        """Stop the reaper, every server and the hub's loop thread."""
        if self._reaper is not None:
            self._reaper.cancel()
            self._reaper = None
        if self.loop is not None and not self.loop.is_closed():
            await self._on_hub(self._close())
        thread, loop = self._thread, self.loop
        if thread is not None and loop is not None:
            loop.call_soon_threadsafe(loop.stop)
            await asyncio.to_thread(thread.join, 5)
            loop.close()
            self.loop, self._thread = None, None

    async def _close(self) -> None:
        robots, self._robots = list(self._robots.values()), {}
        for rv in robots:
            await rv.stop()


_CREATE_LOCK = threading.Lock()


def get_viz(app: Any) -> VizHub:
    """The app's :class:`VizHub`, created on first use (``app.state.db``, the link's bus;
    ``app.state.viz_settings`` overrides the settings)."""
    hub: VizHub | None = getattr(app.state, "viz", None)
    if hub is not None:
        return hub
    from backend.link.hub import get_link

    with _CREATE_LOCK:
        hub = getattr(app.state, "viz", None)
        if hub is None:
            settings = getattr(app.state, "viz_settings", None) or VizSettings()
            hub = VizHub(app.state.db, get_link(app).bus, settings)
            app.state.viz = hub
    return hub
