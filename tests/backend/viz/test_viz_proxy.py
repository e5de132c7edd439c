"""The viewer proxy end to end: a Python client speaking viser's protocol connects THROUGH the
console (real uvicorn, real viser server on 127.0.0.1), is refused without login, from another
clinic and cross-site; receives a pose per telemetry sample during a simulated session; a late
joiner sees the current pose at once; the share request is dropped (and would not be, sent
to viser directly)."""

from __future__ import annotations

import asyncio
import contextlib
from typing import Any

import httpx
import pytest
import viser
from viz_helpers import new_session_id, pose_q, sample_of_angle, wait_until
from websockets.exceptions import InvalidStatus

from backend.viz.style import NODES
from backend.viz.wire import ViewerClient, encode_client_message, z_angle

pytestmark = pytest.mark.timeout(90)
SHOULDER = NODES["shoulder"]


def _ws_status(url: str, cookie: str | None, origin: str | None = None) -> int:
    async def go() -> int:
        try:
            async with ViewerClient(url, cookie, origin):
                return 101
        except InvalidStatus as exc:
            return int(exc.response.status_code)

    return asyncio.run(go())


def test_page_and_socket_refusals(vw: Any) -> None:
    a, b = vw.robot("a"), vw.robot("b")
    ca, cb = vw.clients.a_therapist, vw.clients.b_therapist
    # the page: 401 without login, 404 for another clinic's robot or a bad id, API keys 403
    assert httpx.get(vw.page_url(a)).status_code == 401
    assert httpx.get(vw.page_url(a), headers={"Cookie": vw.cookie(cb)}).status_code == 404
    bad = vw.page_url("not-a-uuid")
    assert httpx.get(bad, headers={"Cookie": vw.cookie(ca)}).status_code == 404
    key = {"Authorization": f"Bearer {vw.world.a.api_key}"}
    assert httpx.get(vw.page_url(a), headers=key).status_code == 403
    r = httpx.get(vw.page_url(a), headers={"Cookie": vw.cookie(ca)})
    assert r.status_code == 200
    assert r.headers["content-type"].startswith("text/html")
    assert r.headers["cache-control"] == "no-cache"
    assert "frame-ancestors 'self'" in r.headers["content-security-policy"]
    from pathlib import Path

    shipped = (Path(viser.__file__).parent / "client/build/index.html").read_bytes()
    assert r.content == shipped  # viser's own installed client, byte for byte
    again = httpx.get(
        vw.page_url(a), headers={"Cookie": vw.cookie(ca), "If-None-Match": r.headers["etag"]}
    )
    assert again.status_code == 304
    # the socket: same rules, plus no cross-site origin and the viser subprotocol required
    assert _ws_status(vw.ws_url(a), None) == 401
    assert _ws_status(vw.ws_url(a), "pneumarm_session=forged") == 401
    assert _ws_status(vw.ws_url(a), vw.cookie(cb)) == 404
    assert _ws_status(vw.ws_url(b), vw.cookie(ca)) == 404
    assert _ws_status(vw.ws_url("nope"), vw.cookie(ca)) == 404
    assert _ws_status(vw.ws_url(a), vw.cookie(ca), origin="https://evil.example") == 403
    assert _ws_status(vw.ws_url(a), vw.cookie(ca)) == 101
    assert _ws_status(vw.ws_url(b), vw.cookie(cb)) == 101


def _shoulder_angles(frames: list[Any]) -> list[float]:
    return [
        z_angle(m["wxyz"])
        for f in frames
        for m in f.messages
        if m["type"] == "SetOrientationMessage" and m["name"] == SHOULDER
    ]


def test_poses_at_rate_through_the_proxy(vw: Any) -> None:
    """30 Hz telemetry in 0.1 s bursts (the link's pattern): every sample becomes its own pose
    message (not only the newest of each burst, which would be 10 Hz)."""
    rid = vw.robot()
    c = vw.clients.a_therapist
    sid = new_session_id()
    bursts = 30  # 3 s, 90 samples

    async def watch() -> tuple[str | None, list[Any]]:
        frames: list[Any] = []
        async with ViewerClient(vw.ws_url(rid), vw.cookie(c)) as viewer:
            frames.extend(await viewer.replay())
            loop = asyncio.get_running_loop()
            pub = loop.run_in_executor(None, vw.stream, rid, sid, bursts)
            while not pub.done():
                with contextlib.suppress(TimeoutError):
                    frames.append(await viewer.frame(timeout=0.5))
            await pub
            end = loop.time() + 1.0
            while loop.time() < end:
                try:
                    frames.append(await viewer.frame(timeout=0.3))
                except TimeoutError:
                    break
            return viewer.subprotocol, frames

    proto, frames = asyncio.run(watch())
    assert proto == f"viser-v{viser.__version__}"
    names = {m.get("name") for f in frames[:4] for m in f.messages}
    assert SHOULDER in names and NODES["handle"] in names  # the scene arrives first
    shown = {sample_of_angle(a) for a in _shoulder_angles(frames)}
    samples = set(range(bursts * 3))
    got = len(shown & samples)
    # paced: well above one pose per burst; on a loaded machine a few may be coalesced away
    assert got >= 2 * bursts, f"{got} of {len(samples)} samples shown"
    assert bursts * 3 - 1 in shown  # the newest sample is always shown
    rv = vw.hub.get(rid)
    assert rv is not None and rv.feed.session_id == sid
    assert rv.scene.state == "running"
    wait_until(lambda: rv.viewers == 0, what="viewer left")


def test_late_joiner_sees_the_current_state(vw: Any) -> None:
    rid = vw.robot()
    c = vw.clients.a_therapist

    async def first_frames() -> list[Any]:
        async with ViewerClient(vw.ws_url(rid), vw.cookie(c)) as viewer:
            return await viewer.replay()

    asyncio.run(first_frames())  # starts the robot's view
    vw.stream(rid, new_session_id(), 5, start=100)
    rv = vw.hub.get(rid)
    want = pose_q(114)[0]
    wait_until(lambda: abs(rv.scene.live.q[0] - want) < 1e-9, what="last pose applied")
    frames = asyncio.run(first_frames())
    angles = _shoulder_angles(frames)
    assert angles and abs(angles[-1] - want) < 1e-6
    labels = {m.get("name"): m for f in frames for m in f.messages}
    assert NODES["status_label"] in labels


def test_share_request_is_dropped(vw: Any, monkeypatch: pytest.MonkeyPatch) -> None:
    rid = vw.robot()
    c = vw.clients.a_therapist

    async def start() -> None:
        async with ViewerClient(vw.ws_url(rid), vw.cookie(c)) as viewer:
            await viewer.frame()

    asyncio.run(start())
    rv = vw.hub.get(rid)
    calls: list[str] = []
    # never reach share.viser.studio: record instead
    monkeypatch.setattr(rv.server, "request_share_url", lambda *a, **k: calls.append("share"))
    monkeypatch.setattr(rv.server, "disconnect_share_url", lambda *a, **k: calls.append("bye"))
    box_uuid = rv.layer_boxes["limits"]._impl.uuid  # the id the browser echoes

    async def through_proxy() -> None:
        async with ViewerClient(vw.ws_url(rid), vw.cookie(c)) as viewer:
            await viewer.frame()
            await viewer.send({"type": "ShareUrlRequest"})
            await viewer.send({"type": "ShareUrlDisconnect"})
            await viewer.ws.send("not binary")  # type: ignore[union-attr]
            await viewer.ws.send(b"\xc1 not msgpack")  # type: ignore[union-attr]
            # a GUI update still passes: untick "Joint limits"
            await viewer.send(
                {"type": "GuiUpdateMessage", "uuid": box_uuid, "updates": {"value": False}}
            )
            await asyncio.sleep(0.5)

    asyncio.run(through_proxy())
    wait_until(lambda: rv.scene.layers["limits"] is False, what="GUI update forwarded")
    assert vw.hub.blocked["ShareUrlRequest"] == 1
    assert vw.hub.blocked["ShareUrlDisconnect"] == 1
    assert vw.hub.blocked["text-frame"] == 1 and vw.hub.blocked["undecodable"] == 1
    assert calls == []

    async def direct() -> None:  # the same frame straight to viser's port does trigger it
        from websockets.asyncio.client import connect

        async with connect(
            f"ws://127.0.0.1:{rv.port}/", subprotocols=[f"viser-v{viser.__version__}"]
        ) as ws:
            await ws.send(encode_client_message({"type": "ShareUrlRequest"}))
            await asyncio.sleep(0.3)

    asyncio.run(direct())
    wait_until(lambda: calls == ["share"], what="direct share request handled by viser")


def test_version_mismatch_is_relayed(vw: Any) -> None:
    rid = vw.robot()
    c = vw.clients.a_therapist

    async def go() -> tuple[int | None, str]:
        from websockets.asyncio.client import connect
        from websockets.exceptions import ConnectionClosed

        async with connect(
            vw.ws_url(rid),
            subprotocols=["viser-v0.0.1"],
            additional_headers={"Cookie": vw.cookie(c)},
        ) as ws:
            with contextlib.suppress(ConnectionClosed):
                await asyncio.wait_for(ws.recv(), 10)
            return ws.close_code, ws.close_reason or ""

    code, reason = asyncio.run(go())
    assert code == 1002 and "Version mismatch" in reason


def test_logout_ends_the_view(vw: Any) -> None:
    """The login is re-checked while viewing (recheck_s = 0.5 s here): a logout closes 4401."""
    from backend_testkit import make_client

    rid = vw.robot()
    c = make_client(vw.app, "a_therapist_2")
    c.login(vw.world.a.therapist.email)
    cookie = vw.cookie(c)

    async def go() -> int | None:
        from websockets.exceptions import ConnectionClosed

        async with ViewerClient(vw.ws_url(rid), cookie) as viewer:
            await viewer.frame()
            loop = asyncio.get_running_loop()
            r = await loop.run_in_executor(None, c.post, "/api/v1/auth/logout")
            assert r.status_code in (200, 204), r.text
            try:
                while True:
                    await viewer.frame(timeout=10)
            except ConnectionClosed:
                pass
            return viewer.ws.close_code  # type: ignore[union-attr]

    assert asyncio.run(go()) == 4401
    c.close()


def test_shutdown_stops_the_viser_servers(vw: Any) -> None:
    """The router's lifespan (merged into the app's) stops every robot's server at exit."""
    import socket

    rid = vw.robot()
    c = vw.clients.a_therapist

    async def start() -> None:
        async with ViewerClient(vw.ws_url(rid), vw.cookie(c)) as viewer:
            await viewer.frame()

    asyncio.run(start())
    rv = vw.hub.get(rid)
    port = rv.port
    with socket.create_connection(("127.0.0.1", port), timeout=2):
        pass  # listening
    vw.server.stop()
    assert vw.hub.robots() == []
    with pytest.raises(OSError):
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
