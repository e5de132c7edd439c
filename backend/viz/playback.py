"""Playback on the ghost arm: an exercise preview (:mod:`backend.viz.preview`) or a recorded
session (:mod:`backend.viz.replay`).

- :class:`Timeline`: play / pause / seek / speed over ``[0, duration]`` s; pure (every method
  takes the clock value ``now``), so its timing is tested with a fake clock.
- :class:`Track`: the samples to play (time, joint angles, optional reference and state) and
  the path drawn behind the ghost.
- :class:`Player`: binds a timeline and a track to the scene's ghost layer and to viser GUI
  controls (play/pause, a time slider to scrub, a speed dropdown, close). The REST endpoints of
  :mod:`backend.viz.router` call :meth:`Player.control` too. The controls are shared by every
  viewer of the robot (one scene per robot). Thread-safe: GUI callbacks run on viser's thread
  pool, REST calls on the app's loop.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from backend.viz.config import VizSettings
from backend.viz.scene import ArmScene
from backend.viz.style import state_name
from controller.kinematics.planar import fk_batch

__all__ = ["PlaybackError", "Player", "Timeline", "Track", "fmt_time"]

FloatArray = npt.NDArray[np.float64]
Kind = Literal["preview", "replay"]
TRAIL_POINTS = 200


class PlaybackError(ValueError):
    """A playback request that cannot be honoured (the message says which value and why)."""


def fmt_time(seconds: float) -> str:
    """``m:ss.s`` (``h:mm:ss`` from one hour)."""
    seconds = max(0.0, seconds)
    if seconds >= 3600:
        h, rest = divmod(int(seconds), 3600)
        return f"{h}:{rest // 60:02d}:{rest % 60:02d}"
    m, s = divmod(seconds, 60.0)
    return f"{int(m)}:{s:04.1f}"


class Timeline:
    """Playback clock over ``[0, duration]`` s at one of ``speeds`` (pure; see the module doc).

    The position is ``anchor + (now - anchor_time) * speed`` while playing, clamped to the
    duration; reaching the end pauses there (:meth:`tick`), and :meth:`play` at the end starts
    again from 0."""

    def __init__(self, duration: float, speeds: Sequence[float], speed: float = 1.0) -> None:
        if not math.isfinite(duration) or duration < 0:
            raise PlaybackError(f"duration must be a finite number >= 0 s, got {duration!r}")
        self.duration = float(duration)
        self.speeds = tuple(float(v) for v in speeds)
        self._check_speed(speed)
        self.speed = float(speed)
        self.playing = False
        self._anchor = 0.0
        self._anchor_time = 0.0

    def _check_speed(self, speed: float) -> None:
        if not any(abs(speed - v) < 1e-9 for v in self.speeds):
            allowed = ", ".join(f"{v:g}" for v in self.speeds)
            raise PlaybackError(f"speed must be one of {allowed} (x), got {speed!r}")

    def position(self, now: float) -> float:
        pos = self._anchor
        if self.playing:
            pos += (now - self._anchor_time) * self.speed
        return min(max(pos, 0.0), self.duration)

    def ended(self, now: float) -> bool:
        return self.position(now) >= self.duration

    def _rebase(self, now: float, position: float) -> None:
        self._anchor, self._anchor_time = min(max(position, 0.0), self.duration), now

    def play(self, now: float) -> None:
        pos = self.position(now)
        self._rebase(now, 0.0 if pos >= self.duration else pos)
        self.playing = self.duration > 0

    def pause(self, now: float) -> None:
        self._rebase(now, self.position(now))
        self.playing = False

    def toggle(self, now: float) -> None:
        (self.pause if self.playing else self.play)(now)

    def seek(self, position: float, now: float) -> None:
        if not math.isfinite(position):
            raise PlaybackError(f"position must be a finite number of seconds, got {position!r}")
        self._rebase(now, position)

    def set_speed(self, speed: float, now: float) -> None:
        self._check_speed(speed)
        self._rebase(now, self.position(now))
        self.speed = float(speed)

    def tick(self, now: float) -> float:
        """The position at ``now``, pausing at the end."""
        pos = self.position(now)
        if self.playing and pos >= self.duration:
            self._rebase(now, self.duration)
            self.playing = False
        return pos


@dataclass(frozen=True)
class Track:
    """Samples to play: ``t`` (N,) s from 0, ascending; ``q`` (N, 2) rad (the ghost arm);
    ``q_ref`` (N, 2) rad or None (the target); ``state`` (N,) runtime state codes or None;
    ``path`` (M, 2) m drawn behind the ghost (the reference)."""

    kind: Kind
    title: str
    t: FloatArray
    q: FloatArray
    path: FloatArray
    l1: float
    l2: float
    q_ref: FloatArray | None = None
    state: FloatArray | None = None
    p: FloatArray = field(init=False)

    def __post_init__(self) -> None:
        n = self.t.shape[0]
        if n < 1 or self.q.shape != (n, 2):
            raise PlaybackError(f"a track needs t (N,) and q (N, 2) with N >= 1, got {n} samples")
        if n > 1 and not bool(np.all(np.diff(self.t) >= 0)):
            raise PlaybackError("track times must be ascending")
        object.__setattr__(self, "p", fk_batch(self.q, self.l1, self.l2))

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def at(self, pos: float) -> tuple[FloatArray, FloatArray | None, str | None]:
        """(q (2,), q_ref (2,) or None, state name or None) at ``pos`` s, linear in between."""
        tt = self.t[0] + pos
        q = np.array([np.interp(tt, self.t, self.q[:, j]) for j in (0, 1)])
        qr = None
        if self.q_ref is not None:
            qr = np.array([np.interp(tt, self.t, self.q_ref[:, j]) for j in (0, 1)])
        st = None
        if self.state is not None:
            i = int(np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, len(self.t) - 1))
            st = state_name(float(self.state[i]))
        return q, qr, st

    def trail(self, pos: float, seconds: float) -> FloatArray:
        """Handle positions (K, 2) m of the last ``seconds`` before ``pos`` (at most
        :data:`TRAIL_POINTS`)."""
        tt = self.t[0] + pos
        i0 = int(np.searchsorted(self.t, tt - seconds, side="left"))
        i1 = int(np.searchsorted(self.t, tt, side="right"))
        seg = self.p[i0:i1]
        if seg.shape[0] > TRAIL_POINTS:
            seg = seg[np.linspace(0, seg.shape[0] - 1, TRAIL_POINTS).astype(int)]
        return seg


class Player:
    """The robot's playback (see the module doc). One track at a time."""

    def __init__(
        self,
        scene: ArmScene,
        settings: VizSettings | None = None,
        clock: Callable[[], float] = time.monotonic,
        gui: bool = True,
    ) -> None:
        self.scene, self.s, self.clock = scene, settings or VizSettings(), clock
        self.track: Track | None = None
        self.timeline: Timeline | None = None
        self._lock = threading.RLock()
        self._wake: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._last_trail = -math.inf
        self._last_slider = -math.inf
        self.gui: dict[str, Any] = {}
        if gui:
            self._build_gui()

    # --- GUI --------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        g = self.scene.server.gui
        folder = g.add_folder("Playback", visible=False)
        with folder:
            title = g.add_markdown("")
            play = g.add_button("Play / pause")
            slider = g.add_slider("Time (s)", min=0.0, max=1.0, step=0.1, initial_value=0.0)
            speed = g.add_dropdown("Speed", options=("1x",), initial_value="1x")
            close = g.add_button("Close")
        self.gui = {"folder": folder, "title": title, "play": play, "slider": slider,
                    "speed": speed, "close": close}  # fmt: skip

        def on_play(_: Any) -> None:
            self.control("toggle")

        def on_slider(event: Any) -> None:
            if event.client is not None:  # a viewer scrubbed (programmatic sets have no client)
                self.control("seek", position=float(slider.value))

        def on_speed(event: Any) -> None:
            if event.client is not None:
                self.control("speed", speed=float(str(speed.value).rstrip("x")))

        def on_close(_: Any) -> None:
            self.close()

        play.on_click(on_play)
        slider.on_update(on_slider)
        speed.on_update(on_speed)
        close.on_click(on_close)

    def _sync_gui(self, pos: float, force: bool = False) -> None:
        if not self.gui or self.timeline is None:
            return
        now = self.clock()
        if force or now - self._last_slider >= 0.2:
            self._last_slider = now
            self.gui["slider"].value = round(pos, 1)

    # --- control ----------------------------------------------------------------------------

    def load(self, track: Track, autoplay: bool = False, speed: float = 1.0) -> dict[str, Any]:
        """Show ``track`` on the ghost arm, paused at 0 (or playing with ``autoplay``)."""
        speeds = (0.25, 0.5, 1.0, 2.0, 4.0) if track.kind == "preview" else (1.0, 2.0, 4.0)
        with self._lock:
            timeline = Timeline(track.duration, speeds, speed)
            self.track, self.timeline = track, timeline
            sc = self.scene
            with sc.server.atomic():
                sc.ghost_path(track.path if track.path.shape[0] >= 2 else None)
                sc.ghost_trail(None)
                sc.ghost_visible(True)
                if self.gui:
                    g = self.gui
                    g["title"].content = f"**{track.kind.title()}**: {track.title}"
                    g["slider"].max = max(track.duration, 0.1)
                    g["speed"].options = tuple(f"{v:g}x" for v in speeds)
                    g["speed"].value = f"{speed:g}x"
                    g["folder"].visible = True
            now = self.clock()
            if autoplay:
                timeline.play(now)
            self._apply(now, force=True)
        self._poke()
        return self.status()

    def control(
        self, action: str, *, position: float | None = None, speed: float | None = None
    ) -> dict[str, Any]:
        """``play`` | ``pause`` | ``toggle`` | ``seek`` (``position`` s) | ``speed`` (x) |
        ``close``. Raises :class:`PlaybackError` for a bad action or value, or nothing loaded."""
        if action == "close":
            self.close()
            return self.status()
        with self._lock:
            tl = self.timeline
            if tl is None:
                raise PlaybackError("nothing to play: load a preview or a replay first")
            now = self.clock()
            if action == "play":
                tl.play(now)
            elif action == "pause":
                tl.pause(now)
            elif action == "toggle":
                tl.toggle(now)
            elif action == "seek":
                if position is None:
                    raise PlaybackError("seek needs position (s)")
                tl.seek(position, now)
            elif action == "speed":
                if speed is None:
                    raise PlaybackError("speed needs speed (x)")
                tl.set_speed(speed, now)
                if self.gui:
                    self.gui["speed"].value = f"{tl.speed:g}x"
            else:
                raise PlaybackError(
                    f"action must be play, pause, toggle, seek, speed or close, got {action!r}"
                )
            self._apply(now, force=True)
        self._poke()
        return self.status()

    def close(self) -> None:
        with self._lock:
            self.track, self.timeline = None, None
            self.scene.ghost_visible(False)
            if self.gui:
                self.gui["folder"].visible = False
            self.scene.server.flush()

    def status(self) -> dict[str, Any]:
        with self._lock:
            tl, tr = self.timeline, self.track
            if tl is None or tr is None:
                return {"loaded": False}
            now = self.clock()
            return {
                "loaded": True,
                "kind": tr.kind,
                "title": tr.title,
                "playing": tl.playing and not tl.ended(now),
                "position_s": round(tl.position(now), 4),
                "duration_s": round(tl.duration, 4),
                "speed": tl.speed,
                "speeds": list(tl.speeds),
            }

    @property
    def playing(self) -> bool:
        with self._lock:
            return self.timeline is not None and self.timeline.playing

    # --- ticks ------------------------------------------------------------------------------

    def tick(self, now: float) -> bool:
        """Move the ghost to the timeline's position at ``now``; True while playing."""
        with self._lock:
            if self.timeline is None:
                return False
            self._apply(now)
            return self.timeline.playing

    def _apply(self, now: float, force: bool = False) -> None:
        tl, tr, sc = self.timeline, self.track, self.scene
        if tl is None or tr is None:
            return
        pos = tl.tick(now)
        q, qr, st = tr.at(pos)
        with sc.server.atomic():
            sc.ghost.set_q(float(q[0]), float(q[1]))
            if qr is not None:
                p = fk_batch(qr[None, :], tr.l1, tr.l2)[0]
                sc.ghost_target((float(p[0]), float(p[1])))
            else:
                hx, hy = sc.ghost.handle_xy()
                sc.ghost_target((hx, hy))
            if force or now - self._last_trail >= 1.0 / self.s.trail_hz:
                self._last_trail = now
                sc.ghost_trail(tr.trail(pos, self.s.trail_s))
                mark = "▶" if tl.playing else "⏸"
                parts = [tr.kind.upper(), f"{fmt_time(pos)} / {fmt_time(tl.duration)}",
                         f"{tl.speed:g}×", mark]  # fmt: skip
                if st:
                    parts.insert(1, st)
                sc.ghost_label("  ".join(parts))
        self._sync_gui(pos, force)
        sc.server.flush()

    def _poke(self) -> None:
        loop, wake = self._loop, self._wake
        if loop is not None and wake is not None and not loop.is_closed():
            loop.call_soon_threadsafe(wake.set)

    async def run(self) -> None:
        """Tick at ``playback_hz`` while playing; sleep otherwise (until cancelled)."""
        self._loop, self._wake = asyncio.get_running_loop(), asyncio.Event()
        period = 1.0 / self.s.playback_hz
        while True:
            if not self.tick(self.clock()):
                self._wake.clear()
                if not self.playing:
                    await self._wake.wait()
                continue
            await asyncio.sleep(period)
