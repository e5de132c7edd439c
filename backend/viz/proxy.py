"""The authenticated proxy of a robot's viser page and WebSocket under the console's origin.

- ``GET /api/v1/robots/{robot_id}/viewer/``: viser's own built client
  (``viser/client/build/index.html`` of the installed package, so client and server versions
  always match), ``Cache-Control: no-cache`` with an ETag, a CSP fit for that page (inline
  scripts and WebAssembly; frames only from the console itself). The page derives its
  WebSocket URL from its own: ``ws(s)://<host>/api/v1/robots/{robot_id}/viewer``. Append
  ``?darkMode`` for the dark theme.
- ``WS /api/v1/robots/{robot_id}/viewer``: a byte-for-byte bridge to the robot's viser server
  on 127.0.0.1, echoing the ``viser-v<version>`` subprotocol the browser offers (viser refuses
  another version with close 1002, relayed as is), upstream ``max_size=None``,
  ``compression=None``.

Access: only logged-in users (session cookie) of the robot's clinic: no or an ended login ->
401, a robot of another clinic (or none) -> 404, a cross-site ``Origin`` -> 403 (denial
responses on the upgrade; close codes 4401 / 4404 / 4403 where the server cannot send one).
The login is re-checked every ``recheck_s`` (a logout ends the view, close 4401).

Client -> server frames are decoded (plain msgpack maps with a ``type``, viser's
``Message.deserialize`` format) and dropped when they are: ``ShareUrlRequest`` /
``ShareUrlDisconnect`` (viser always registers their handler, which would open a public tunnel
to share.viser.studio: the share button is also hidden by the theme), file uploads, text
frames, undecodable frames or frames over ``max_client_frame_bytes``. Server -> client frames
pass untouched.

The bridge is pure async streaming on the app's loop (which also serves the robot links): no
decoding of viser's frames, no scene work. Viser -> browser frames go through a bounded
per-viewer buffer (``viewer_queue_frames`` / ``viewer_queue_bytes``): a viewer that does not
keep up (a stalled tab, a slow network) is disconnected with close 1013 ("try again later";
viser's client reconnects and is sent the current scene) rather than backing frames up in
the console process. Frames are never dropped one by one: viser's messages are incremental,
so a gap would corrupt the viewer's scene.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import logging
import uuid
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import msgpack
import viser
from fastapi import APIRouter, Request, Response, WebSocket
from fastapi.responses import JSONResponse
from starlette.websockets import WebSocketDisconnect, WebSocketState
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed
from websockets.typing import Subprotocol

from backend.core.deps import CurrentUser, DbSession
from backend.core.errors import NotFoundError
from backend.core.security import SESSION_COOKIE
from backend.viz.data import Denied, robot_ref, viewer_robot
from backend.viz.server import RobotViz, VizHub, get_viz

__all__ = [
    "BLOCKED_CLIENT_MESSAGES",
    "VIEWER_CSP",
    "client_frame_verdict",
    "router",
    "viser_page",
]

log = logging.getLogger("pneumarm.viz.proxy")
router = APIRouter()

BLOCKED_CLIENT_MESSAGES = frozenset(
    {"ShareUrlRequest", "ShareUrlDisconnect", "FileTransferStartUpload", "FileTransferPart"}
)
SUBPROTOCOL_PREFIX = "viser-v"
CLOSE_WAIT_S = 5.0  # at most this long to flush a closing bridge or to send the close frame
VIEWER_CSP = (
    "default-src 'self'; script-src 'self' 'unsafe-inline' 'unsafe-eval' 'wasm-unsafe-eval' blob:;"
    " worker-src 'self' blob:; style-src 'self' 'unsafe-inline'; img-src 'self' data: blob:;"
    " font-src 'self' data:; connect-src 'self' ws: wss: data: blob:; frame-ancestors 'self';"
    " base-uri 'self'; form-action 'self'; object-src 'none'"
)
_PAGE: tuple[bytes, str] | None = None


def viser_page() -> tuple[bytes, str]:
    """(viser's installed ``client/build/index.html``, its ETag), read once."""
    global _PAGE
    if _PAGE is None:
        path = Path(viser.__file__).parent / "client" / "build" / "index.html"
        body = path.read_bytes()
        tag = hashlib.sha256(body).hexdigest()[:20]
        _PAGE = (body, f'"viser-{viser.__version__}-{tag}"')
    return _PAGE


@router.get(
    "/{robot_id}/viewer/",
    summary="The robot's 3D view (viser's page; embed it in an iframe)",
    response_class=Response,
    responses={200: {"content": {"text/html": {}}}, 304: {"description": "Not modified"}},
)
def viewer_page(robot_id: str, request: Request, db: DbSession, user: CurrentUser) -> Response:
    try:
        rid = uuid.UUID(robot_id)
    except ValueError:
        raise NotFoundError(f"robot {robot_id} not found") from None
    robot_ref(db, user.clinic_id, rid)
    body, etag = viser_page()
    headers = {
        "Cache-Control": "no-cache",
        "ETag": etag,
        "Content-Security-Policy": VIEWER_CSP,
        "X-Frame-Options": "SAMEORIGIN",
    }
    if request.headers.get("if-none-match") == etag:
        return Response(status_code=304, headers=headers)
    return Response(body, media_type="text/html; charset=utf-8", headers=headers)


def client_frame_verdict(data: bytes | None, max_bytes: int) -> tuple[bool, str]:
    """Whether a client -> server frame may reach viser, and its message type (or why not).

    ``data`` is the frame's bytes (None for a text frame: viser's client only sends binary)."""
    if data is None:
        return False, "text-frame"
    if len(data) > max_bytes:
        return False, "oversized"
    try:
        msg = msgpack.unpackb(data, raw=False, strict_map_key=False)
    except Exception:
        return False, "undecodable"
    kind = msg.get("type") if isinstance(msg, dict) else None
    if not isinstance(kind, str):
        return False, "untyped"
    if kind in BLOCKED_CLIENT_MESSAGES:
        return False, kind
    return True, kind


def _origin_ok(ws: WebSocket) -> bool:
    origin = ws.headers.get("origin")
    if origin is None:
        return True  # not a browser
    settings = getattr(ws.app.state, "settings", None)
    if origin in (getattr(settings, "allowed_origins", None) or []):
        return True
    return urlsplit(origin).netloc == ws.headers.get("host", "")


async def _deny(ws: WebSocket, status: int, detail: str) -> None:
    slug = {400: "bad-request", 401: "unauthenticated", 404: "not-found"}.get(status, "forbidden")
    title = {400: "Bad Request", 401: "Authentication Required", 404: "Not Found"}
    body = {
        "type": "urn:pneumarm:problem:" + slug,
        "title": title.get(status, "Forbidden"),
        "status": status,
        "detail": detail,
    }
    if "websocket.http.response" in ws.scope.get("extensions", {}):
        await ws.send_denial_response(
            JSONResponse(body, status_code=status, media_type="application/problem+json")
        )
    else:
        await ws.close(code=4000 + status, reason=detail[:120])


@router.websocket("/{robot_id}/viewer")
async def viewer_socket(websocket: WebSocket, robot_id: str) -> None:
    """Bridge a logged-in viewer to the robot's viser server (see the module doc)."""
    hub = get_viz(websocket.app)
    if not _origin_ok(websocket):
        await _deny(websocket, 403, "cross-origin viewer connections are not allowed")
        return
    token = websocket.cookies.get(SESSION_COOKIE)
    database = websocket.app.state.db
    try:
        _, robot = await asyncio.to_thread(viewer_robot, database, token, robot_id)
    except Denied as d:
        await _deny(websocket, d.status, d.detail)
        return
    offered = list(websocket.scope.get("subprotocols") or [])
    proto = next((p for p in offered if p.startswith(SUBPROTOCOL_PREFIX)), None)
    if proto is None:
        await _deny(websocket, 400, f"offer the {SUBPROTOCOL_PREFIX}<version> subprotocol")
        return
    rv = await hub.ensure(robot)
    try:
        upstream = await connect(
            f"ws://127.0.0.1:{rv.port}/",
            subprotocols=[Subprotocol(proto)],
            max_size=None,
            compression=None,
            open_timeout=5,
            ping_interval=None,
        )
    except Exception as exc:
        log.warning("viz: upstream of robot %s unreachable: %s", robot.serial, exc)
        await _deny(websocket, 503, "the 3D view of this robot is not available")
        return
    await websocket.accept(subprotocol=upstream.subprotocol)
    hub.joined(rv)
    try:
        await _bridge(websocket, upstream, hub, rv, token, robot_id)
    finally:
        hub.left(rv)
        with contextlib.suppress(Exception):
            await upstream.close()


async def _bridge(
    ws: WebSocket, upstream: Any, hub: VizHub, rv: RobotViz, token: str | None, robot_id: str
) -> None:
    closing: dict[str, Any] = {}
    queue: asyncio.Queue[bytes | str | None] = asyncio.Queue()
    queued = [0]  # bytes waiting in ``queue``
    max_frames, max_bytes = hub.s.viewer_queue_frames, hub.s.viewer_queue_bytes

    async def down() -> None:  # viser -> buffer, untouched
        try:
            async for frame in upstream:
                data = bytes(frame) if isinstance(frame, bytearray | memoryview) else frame
                if queue.qsize() >= max_frames or queued[0] + len(data) > max_bytes:
                    hub.slow_viewers += 1
                    log.info("viz: a viewer of %s fell behind; disconnected", rv.robot.serial)
                    closing["code"], closing["reason"] = 1013, "viewer too slow; reconnect"
                    return
                queued[0] += len(data)
                queue.put_nowait(data)
        except ConnectionClosed:
            pass
        if upstream.close_code is not None:
            closing["code"], closing["reason"] = upstream.close_code, upstream.close_reason or ""
        queue.put_nowait(None)  # flush what is buffered, then end

    async def send() -> None:  # buffer -> browser
        while True:
            data = await queue.get()
            if data is None:
                return
            queued[0] -= len(data)
            if isinstance(data, bytes):
                await ws.send_bytes(data)
            else:
                await ws.send_text(data)

    async def up() -> None:  # browser -> viser, filtered
        limit = hub.s.max_client_frame_bytes
        while True:
            msg = await ws.receive()
            if msg["type"] == "websocket.disconnect":
                return
            ok, kind = client_frame_verdict(msg.get("bytes"), limit)
            if not ok:
                hub.blocked[kind] += 1
                if kind in BLOCKED_CLIENT_MESSAGES:
                    log.info("viz: dropped a %s from a viewer of %s", kind, rv.robot.serial)
                continue
            await upstream.send(msg["bytes"])

    async def recheck() -> None:
        while True:
            await asyncio.sleep(hub.s.recheck_s)
            try:
                await asyncio.to_thread(viewer_robot, ws.app.state.db, token, robot_id)
            except Denied:
                closing["code"], closing["reason"] = 4401, "the login session has ended"
                return

    reader = asyncio.create_task(down())
    tasks = [reader] + [asyncio.create_task(c) for c in (send(), up(), recheck())]
    try:
        done, _ = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        if done == {reader} and closing.get("code") != 1013:
            # viser closed: deliver what is buffered (bounded, in bounded time) before closing
            await asyncio.wait(tasks[1:], timeout=CLOSE_WAIT_S, return_when=asyncio.FIRST_COMPLETED)
    except WebSocketDisconnect:
        pass
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await t
    if ws.client_state == WebSocketState.CONNECTED:
        code = int(closing.get("code") or 1000)
        with contextlib.suppress(Exception):  # a stalled viewer may never take the close frame
            await asyncio.wait_for(
                ws.close(code=code if code != 1005 else 1000, reason=closing.get("reason", "")),
                CLOSE_WAIT_S,
            )
