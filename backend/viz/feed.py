"""Live poses from the bus (:class:`backend.live.bus.LiveBus`) into a robot's scene.

The link publishes telemetry decimated to ``PNEUMARM_LINK_LIVE_RATE_HZ`` (50 Hz) in bursts:
one bus message per controller ``TelemetryBatch`` (every 0.1 s by default, so 5 samples per
message). Showing only the newest sample of each burst would move the arm at 10 Hz.
:class:`Playout` paces each burst out at the samples' own spacing, starting at once: the first
sample of a burst is due when it arrives, the k-th ``t_k - t_0`` later. A burst arriving while
the previous one is still being paced out (jitter) is merged behind its leftovers and the lot
is spread over the new burst's span, so the lag never grows. The cost is a bounded extra delay
for the later samples of a burst (its span, 80 ms at the defaults), measured by
``pneumarm bench viz``.

Frames: at most ``pose_hz`` pose frames per second (``PNEUMARM_VIZ_POSE_HZ``, 50 by default)
on a fixed grid (slots ``1 / pose_hz`` apart), so a late tick does not push the next frames
back (the next one may follow it after ``0.5 / pose_hz``). A frame shows the *newest* due
sample only: samples that fell due together (a late
tick on a busy machine, or telemetry faster than ``pose_hz``) are coalesced (they still go into
the trail, counted in ``superseded``), never queued as a backlog. A frame's updates (arm,
target, badge, trail) go in one ``server.atomic()`` block and are flushed at once (no wait for
viser's 60 Hz window). The trail is re-sent at most ``trail_hz`` and the error text
``error_hz``.

Other bus messages: ``state`` (badge, alarms; moves the arm from ``q`` only when no telemetry
came for ``state_pose_after_s``: an idle robot), ``link`` (offline badge), ``session`` (a
finished session hides the target), ``event`` (the last alarm or stop shown in the badge).
A new ``session_id`` calls ``on_session`` (the server loads the patient and the reference path).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from backend.viz.config import VizSettings
from backend.viz.scene import ArmScene
from backend.viz.style import state_name
from controller.kinematics.planar import fk
from controller.model import units

__all__ = ["LiveFeed", "Playout", "Sample", "samples_of"]

log = logging.getLogger("pneumarm.viz.feed")
TRAIL_POINTS = 80  # the trail is drawn with at most this many points (oldest and newest kept)
MIN_FRAME_GAP = 0.5  # a late frame is followed no sooner than MIN_FRAME_GAP / pose_hz
RESTART_GAP_S = 1.0  # a sample this much before the last one starts a new clock (new session)


@dataclass(frozen=True, slots=True)
class Sample:
    """One live telemetry sample: ``t`` s since session start; ``q`` measured and ``q_ref``
    reference joint angles (rad, None when not measured); runtime ``state`` name; ``arrived``
    monotonic time its bus message was handled (s)."""

    t: float
    q: tuple[float, float] | None
    q_ref: tuple[float, float] | None
    state: str | None
    arrived: float


def _pair(a: Sequence[Any] | None, b: Sequence[Any] | None, i: int) -> tuple[float, float] | None:
    if a is None or b is None or i >= len(a) or i >= len(b):
        return None
    x, y = a[i], b[i]
    if x is None or y is None:
        return None
    x, y = float(x), float(y)
    return (x, y) if math.isfinite(x) and math.isfinite(y) else None


def samples_of(msg: dict[str, Any], arrived: float) -> list[Sample]:
    """The samples of a bus ``telemetry`` message (``t`` list + ``channels`` dict, SI)."""
    t = msg.get("t") or []
    ch = msg.get("channels") or {}
    states = ch.get("state")
    out = []
    for i, ti in enumerate(t):
        if ti is None or not math.isfinite(float(ti)):
            continue
        st = states[i] if states is not None and i < len(states) else None
        out.append(
            Sample(
                t=float(ti),
                q=_pair(ch.get("q_shoulder"), ch.get("q_elbow"), i),
                q_ref=_pair(ch.get("q_ref_shoulder"), ch.get("q_ref_elbow"), i),
                state=state_name(st),
                arrived=arrived,
            )
        )
    return out


def _notable(event: dict[str, Any]) -> bool:
    """Events shown in the badge: high priority, alarms, stops, faults, limit hits."""
    kinds = ("alarm", "stop", "estop", "fault", "limit_hit")
    return event.get("priority") == "high" or event.get("kind") in kinds


class Playout:
    """Paces bursts of samples (pure: the caller passes the clock). See the module doc."""

    def __init__(self, max_span: float = 0.3, min_gap: float = 1.0 / 60.0) -> None:
        self.max_span, self.min_gap = max_span, min_gap
        self._queue: deque[tuple[float, Sample]] = deque()  # (due, sample), due ascending
        self._last_t: float | None = None

    def push(self, now: float, samples: Sequence[Sample]) -> list[Sample]:
        """Queue a burst (samples in time order), its first sample due ``now`` and the others
        at their telemetry spacing (a span over ``max_span`` is squeezed into it). Samples of
        the previous burst still queued (it came early, or the ticks ran late) are merged in
        front: the whole queue is then spread evenly over the new burst's span, so its newest
        sample is due exactly when it would have been alone (the lag never grows). Only what
        does not fit at ``min_gap`` spacing is superseded: those oldest samples are returned
        (not to be shown, but to go into the trail). Samples not newer than the last one pushed
        are ignored, unless the clock went back by more than :data:`RESTART_GAP_S` (a new
        session)."""
        fresh = []
        for s in samples:
            last = self._last_t
            if last is not None and s.t <= last and last - s.t < RESTART_GAP_S:
                continue
            self._last_t = s.t
            fresh.append(s)
        if not fresh:
            return []
        t0 = fresh[0].t
        span = fresh[-1].t - t0
        k = self.max_span / span if span > self.max_span else 1.0
        span *= k
        if not self._queue:
            self._queue.extend((now + max(0.0, (s.t - t0) * k), s) for s in fresh)
            return []
        merged = [s for _, s in self._queue] + fresh
        room = int(span / self.min_gap + 1e-9) + 1 if self.min_gap > 0 else len(merged)
        cut = max(0, len(merged) - max(room, len(fresh)))
        superseded, merged = merged[:cut], merged[cut:]
        self._queue.clear()
        n = len(merged)
        self._queue.extend(
            (now + (span * i / (n - 1) if n > 1 else 0.0), s) for i, s in enumerate(merged)
        )
        return superseded

    def pop(self, now: float) -> Sample | None:
        """The oldest sample due at ``now`` (None if none is due)."""
        if not self._queue or self._queue[0][0] > now:
            return None
        return self._queue.popleft()[1]

    def pop_latest(self, now: float) -> tuple[Sample | None, list[Sample]]:
        """The newest sample due at ``now`` (None if none is due) and the older due ones it
        coalesces (not to be shown: they go into the trail). Nothing is kept as a backlog."""
        older: list[Sample] = []
        latest = None
        while self._queue and self._queue[0][0] <= now:
            if latest is not None:
                older.append(latest)
            latest = self._queue.popleft()[1]
        return latest, older

    def next_due(self) -> float | None:
        return self._queue[0][0] if self._queue else None

    def __len__(self) -> int:
        return len(self._queue)


class LiveFeed:
    """Turns one robot's bus messages into scene updates (see the module doc).

    :meth:`handle` and :meth:`tick` are synchronous and take the clock value, so tests drive
    them with a fake clock; :meth:`run` is the asyncio loop over a bus subscription."""

    def __init__(
        self,
        scene: ArmScene,
        settings: VizSettings | None = None,
        *,
        on_session: Callable[[str | None], None] | None = None,
        flush: Callable[[], None] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.scene = scene
        self.s = settings or VizSettings()
        self.on_session = on_session
        self.clock = clock
        self._flush = flush or scene.server.flush
        self._atomic = scene.server.atomic
        self.frame_period = 1.0 / self.s.pose_hz
        self.next_frame = -math.inf  # the next pose frame's slot on the pose_hz grid
        self.playout = Playout(self.s.max_pace_span_s, 1.0 / self.s.pose_hz)
        self.trail: deque[tuple[float, float, float]] = deque()  # (t, x, y)
        self.session_id: str | None = None
        self.state: str | None = None
        self.online = False
        self.alarms: list[str] = []
        self.last_event = ""
        self.last_telemetry = -math.inf
        self.last_pose = -math.inf
        self.last_trail = -math.inf
        self.poses_applied = 0  # counters (tests, benchmark)
        self.superseded = 0
        self._error_text: str | None = None
        self._last_error = -math.inf
        self._trail_dirty = False
        self._badge: tuple[str | None, bool, str] | None = None

    # --- messages ---------------------------------------------------------------------------

    def handle(self, msg: dict[str, Any], now: float) -> None:
        kind = msg.get("type")
        if kind == "telemetry":
            self.online = True
            self._session(msg.get("session_id"))
            samples = samples_of(msg, now)
            if samples:
                self.last_telemetry = now
                for s in self.playout.push(now, samples):
                    self.superseded += 1
                    self._to_trail(s)
        elif kind == "state":
            self.online = True
            self.state = msg.get("state") or self.state
            self.alarms = [str(a) for a in msg.get("alarms") or []]
            self._session(msg.get("session_id"))
            q = msg.get("q")
            if q and now - self.last_telemetry > self.s.state_pose_after_s:
                with self._atomic():
                    self.scene.set_pose(float(q[0]), float(q[1]))
                self.poses_applied += 1
            self._update_badge()
        elif kind == "link":
            self.online = bool(msg.get("online"))
            if not self.online:
                self.alarms = []
            self._update_badge()
        elif kind == "session":
            status = str(msg.get("status") or "")
            if status in ("completed", "stopped", "aborted"):
                self.scene.set_target(None)
            self.last_event = f"session {status}" if status else self.last_event
            self._update_badge()
        elif kind == "event" and _notable(msg):
            self.last_event = str(msg.get("message") or msg.get("kind") or "")[:80]
            self._update_badge()

    def _session(self, session_id: Any) -> None:
        sid = str(session_id) if session_id else None
        if sid is None or sid == self.session_id:
            return
        self.session_id = sid
        self.trail.clear()
        self._trail_dirty = True
        self.last_event = ""
        if self.on_session is not None:
            self.on_session(sid)

    def _update_badge(self) -> None:
        detail = ", ".join(self.alarms[:3]) or self.last_event
        badge = (self.state, self.online, detail)
        if badge != self._badge:
            self._badge = badge
            self.scene.set_status(self.state, online=self.online, detail=detail)
            self._flush()

    def _to_trail(self, s: Sample) -> None:
        if s.q is None:
            return
        m = self.scene.model
        x, y = fk(s.q[0], s.q[1], m.l1, m.l2)
        self.trail.append((s.t, x, y))
        self._trail_dirty = True

    # --- ticks ------------------------------------------------------------------------------

    def next_wake(self) -> float | None:
        """When :meth:`tick` has something to do next (monotonic s), None if nothing queued."""
        nd = self.playout.next_due()
        if nd is not None:
            nd = max(nd, self.next_frame)
        if self._trail_dirty:
            t = self.last_trail + 1.0 / self.s.trail_hz
            nd = t if nd is None else min(nd, t)
        return nd

    def tick(self, now: float) -> bool:
        """Apply what is due at ``now`` (one frame: at most one pose, the newest due sample);
        True if a pose was sent."""
        sent = False
        with self._atomic():
            if now >= self.next_frame - 1e-9:
                s, older = self.playout.pop_latest(now)
                for o in older:
                    self.superseded += 1
                    self._to_trail(o)
                if s is not None:
                    self._to_trail(s)
                    self._apply(s)
                    self.last_pose = now
                    p = self.frame_period
                    self.next_frame = max(self.next_frame + p, now + MIN_FRAME_GAP * p)
                    sent = True
            if self._trail_dirty and now - self.last_trail >= 1.0 / self.s.trail_hz - 1e-9:
                self._send_trail()
                self.last_trail = now
        if sent:
            self._flush()
        return sent

    def _apply(self, s: Sample) -> None:
        scene, m = self.scene, self.scene.model
        if s.q is not None:
            scene.set_pose(*s.q)
            self.poses_applied += 1
        target = fk(s.q_ref[0], s.q_ref[1], m.l1, m.l2) if s.q_ref is not None else None
        scene.set_target(target)
        if s.state is not None and s.state != self.state:
            self.state = s.state
            self._update_badge()
        self._error_text = self._error(s, target)

    def _error(self, s: Sample, target: tuple[float, float] | None) -> str | None:
        if s.q is None or s.q_ref is None or target is None:
            return None
        m = self.scene.model
        x, y = fk(s.q[0], s.q[1], m.l1, m.l2)
        err = math.hypot(target[0] - x, target[1] - y)
        e1, e2 = (units.to_deg(abs(s.q_ref[i] - s.q[i])) for i in (0, 1))
        return f"tracking error {units.to_mm(err):.0f} mm (shoulder {e1:.1f}°, elbow {e2:.1f}°)"

    def _send_trail(self) -> None:
        self._trail_dirty = False
        if self.trail:
            horizon = self.trail[-1][0] - self.s.trail_s
            while self.trail and self.trail[0][0] < horizon:
                self.trail.popleft()
        pts = np.asarray([(x, y) for _, x, y in self.trail]) if self.trail else None
        if pts is not None and pts.shape[0] > TRAIL_POINTS:  # the wire cost is per point
            pts = pts[np.linspace(0, pts.shape[0] - 1, TRAIL_POINTS).round().astype(int)]
        self.scene.set_trail(pts)
        now = self.clock()
        if now - self._last_error >= 1.0 / self.s.error_hz - 1e-9 or self._error_text is None:
            self._last_error = now
            self.scene.set_error(self._error_text)

    # --- asyncio ----------------------------------------------------------------------------

    async def run(self, subscription: Any) -> None:
        """Consume ``subscription`` (:class:`backend.live.bus.Subscription`) until cancelled."""
        while True:
            wake = self.next_wake()
            now = self.clock()
            timeout = None if wake is None else max(0.0, wake - now)
            msg = None
            if timeout is None or timeout > 0:
                with contextlib.suppress(TimeoutError):
                    msg = await subscription.get(timeout)
            now = self.clock()
            if msg is not None:
                try:
                    self.handle(msg, now)
                except Exception:  # a malformed message must not end the view
                    log.exception("viz feed: message dropped")
            try:
                self.tick(now)
            except Exception:
                log.exception("viz feed: tick failed")
                await asyncio.sleep(0.05)
