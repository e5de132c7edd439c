"""``WS /api/v1/live/robots/{robot_id}``: a console's live view of one robot.

Authenticated by the browser's session cookie (``pneumarm_session``) and scoped to the user's
clinic: no or an ended session -> HTTP 401, a robot of another clinic (or none) -> HTTP 404
(denial responses on the upgrade; servers without that extension get close codes 4401 /
4404). A cross-site page cannot open it: an ``Origin`` header must match the host or
``PNEUMARM_ALLOWED_ORIGINS`` (403 / 4403).

The server sends JSON text frames, one message each, as they come through the live bus
(from whichever server process holds the robot's link):

- ``{"type": "hello", "robot_id", "online", "state", "session_id"}`` first;
- ``{"type": "link", "online": bool, "reason"?}`` when the robot connects or is lost;
- ``{"type": "state", "state", "session_id", "t", "alarms", "q"}`` each robot state report;
- ``{"type": "event", "kind", "priority", "message", "session_id", "t", "at"}`` (alarms,
  stops, faults, limit hits, notes);
- ``{"type": "session", "session_id", "status"}`` when the robot moved its session;
- ``{"type": "telemetry", "session_id", "seq": [...], "t": [...], "channels": {name: [...]}}``
  decimated to ``PNEUMARM_LIVE_CHART_HZ`` (:data:`CHART_HZ`, 30 samples/s on average) for the
  charts, SI units, ``null`` = not measured. The bus itself carries
  ``PNEUMARM_LINK_LIVE_RATE_HZ`` (50 Hz: the 3D view shows every bus sample); each socket
  keeps the samples on a ``1 / CHART_HZ`` grid of the telemetry clock (:class:`ChartDecimator`).

A slow viewer loses the oldest messages, never slows the robot. The login session is
re-checked every :data:`RECHECK_S` seconds (a logout ends the stream, close 4401).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import os
import uuid
from typing import Any
from urllib.parse import urlsplit

from fastapi import APIRouter, WebSocket
from fastapi.responses import JSONResponse
from starlette.websockets import WebSocketDisconnect

from backend.core.security import SESSION_COOKIE, Principal
from backend.link.hub import LinkService, get_link
from backend.robots.repository import RobotRepository

router = APIRouter(prefix="/live", tags=["live"])
RECHECK_S = 30.0


def _chart_hz() -> float:
    try:
        hz = float(os.environ.get("PNEUMARM_LIVE_CHART_HZ", "30"))
    except ValueError:
        return 30.0
    return hz if math.isfinite(hz) and hz > 0 else 30.0


CHART_HZ = _chart_hz()
"""Telemetry samples per second sent to a console's charts (env ``PNEUMARM_LIVE_CHART_HZ``)."""


class ChartDecimator:
    """Keeps the telemetry samples of a bus message that fall on a ``1 / rate`` grid of the
    telemetry clock (``t``): on average ``rate`` samples/s whatever the bus carries (a phase
    accumulator, so 50 Hz in gives 30 Hz out, not 25); a clock going back (a new session) or
    jumping restarts the grid. Messages faster than ``rate`` are thinned; slower ones pass."""

    def __init__(self, rate: float) -> None:
        self.period = 1.0 / rate
        self.next_t: float | None = None

    def __call__(self, msg: dict[str, Any]) -> dict[str, Any] | None:
        t = msg.get("t")
        if not isinstance(t, list) or not t:
            return msg
        keep: list[int] = []
        for i, ti in enumerate(t):
            if not isinstance(ti, int | float) or not math.isfinite(ti):
                continue
            nxt = self.next_t
            if nxt is None or ti < nxt - 10.0 or ti - nxt > self.period:
                nxt = ti  # first sample, a new clock, or a gap: restart the grid here
            if ti >= nxt - 0.1 * self.period:  # rounding of t (4 decimals on the bus)
                keep.append(i)
                nxt += self.period
            self.next_t = nxt
        if len(keep) == len(t):
            return msg
        if not keep:
            return None
        out = dict(msg)
        out["t"] = [t[i] for i in keep]
        if isinstance(msg.get("seq"), list):
            out["seq"] = [msg["seq"][i] for i in keep if i < len(msg["seq"])]
        chans = msg.get("channels")
        if isinstance(chans, dict):
            out["channels"] = {
                k: [v[i] for i in keep if i < len(v)] if isinstance(v, list) else v
                for k, v in chans.items()
            }
        return out


class _Denied(Exception):
    def __init__(self, status: int, detail: str) -> None:
        super().__init__(detail)
        self.status, self.detail = status, detail


def _viewer(link: LinkService, token: str | None, robot_id: str) -> Principal:
    """The logged-in user allowed to view ``robot_id`` (blocking)."""
    from backend.auth.service import session_principal

    if not token:
        raise _Denied(401, "log in first (no session cookie)")
    with link.database.reader() as db:
        principal = session_principal(db, token)
        if principal is None:
            raise _Denied(401, "the session is unknown or has ended")
        try:
            rid = uuid.UUID(robot_id)
        except ValueError:
            raise _Denied(404, f"robot {robot_id} not found") from None
        if RobotRepository(db, principal.clinic_id).get(rid) is None:
            raise _Denied(404, f"robot {robot_id} not found")
    return principal


def _origin_ok(ws: WebSocket) -> bool:
    origin = ws.headers.get("origin")
    if origin is None:
        return True  # not a browser
    allowed = getattr(ws.app.state.settings, "allowed_origins", []) or []
    if origin in allowed:
        return True
    return urlsplit(origin).netloc == ws.headers.get("host", "")


_SLUGS = {401: "unauthenticated", 404: "not-found"}


async def _deny(ws: WebSocket, status: int, detail: str) -> None:
    body = {
        "type": "urn:pneumarm:problem:" + _SLUGS.get(status, "forbidden"),
        "title": {401: "Authentication Required", 404: "Not Found"}.get(status, "Forbidden"),
        "status": status,
        "detail": detail,
    }
    if "websocket.http.response" in ws.scope.get("extensions", {}):
        await ws.send_denial_response(
            JSONResponse(body, status_code=status, media_type="application/problem+json")
        )
    else:
        await ws.close(code=4000 + status, reason=detail[:120])


def _clean(v: Any) -> Any:
    """Non-finite floats -> None (JSON has no NaN), recursively."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    return v


def _json(msg: dict[str, Any]) -> str:
    return json.dumps(_clean(msg), separators=(",", ":"), allow_nan=False, default=str)


@router.websocket("/robots/{robot_id}")
async def live_robot(websocket: WebSocket, robot_id: str) -> None:
    """Stream one robot's state, events and decimated telemetry (see the module doc)."""
    link = get_link(websocket.app)
    if not _origin_ok(websocket):
        await _deny(websocket, 403, "cross-origin live connections are not allowed")
        return
    token = websocket.cookies.get(SESSION_COOKIE)
    try:
        await link.run_db(_viewer, link, token, robot_id)
    except _Denied as d:
        await _deny(websocket, d.status, d.detail)
        return
    await websocket.accept()
    sub = await link.bus.subscribe(robot_id)
    try:
        status = await link.request(robot_id, {"op": "status"})
        online = status.get("status") == "acked"
        await websocket.send_text(
            _json(
                {
                    "type": "hello",
                    "robot_id": robot_id,
                    "online": online,
                    "state": status.get("state") if online else None,
                    "session_id": status.get("session_id") if online else None,
                }
            )
        )
        pump = asyncio.create_task(_pump(websocket, sub))
        recv = asyncio.create_task(_drain_client(websocket))
        check = asyncio.create_task(_recheck(link, token, robot_id))
        done, pending = await asyncio.wait({pump, recv, check}, return_when=asyncio.FIRST_COMPLETED)
        for t in pending:
            t.cancel()
        if check in done and not check.cancelled() and check.exception() is None:
            with contextlib.suppress(Exception):
                await websocket.close(code=4401, reason="the login session has ended")
    except WebSocketDisconnect:
        pass
    finally:
        sub.close()


async def _pump(ws: WebSocket, sub: Any) -> None:
    thin = ChartDecimator(CHART_HZ)
    async for msg in sub:
        if msg.get("type") == "telemetry":
            msg = thin(msg)
            if msg is None:
                continue
        await ws.send_text(_json(msg))


async def _drain_client(ws: WebSocket) -> None:
    """Viewers send nothing meaningful; read until they go."""
    while True:
        frame = await ws.receive()
        if frame["type"] == "websocket.disconnect":
            return


async def _recheck(link: LinkService, token: str | None, robot_id: str) -> None:
    """Return when the viewer's login session is no longer valid."""
    while True:
        await asyncio.sleep(RECHECK_S)
        try:
            await link.run_db(_viewer, link, token, robot_id)
        except _Denied:
            return
