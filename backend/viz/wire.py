"""Viser's wire format as a browser speaks it, for tests and benchmarks (read from viser 1.1.1's
``infra/_infra.py`` and ``infra/_messages.py``), and the live telemetry message the link puts on
the bus.

Server -> client frame: ``[8 B uncompressed size LE][8 B compressed size LE][zstd msgpack]
[padding to 8 B][raw binary buffers]``; the msgpack map holds ``messages`` (each a map with its
``type``), ``timestampSec`` (the server's ``time.perf_counter()`` when it built the frame: on
Linux the same CLOCK_MONOTONIC as ``time.monotonic()`` in every process of the machine) and
``binaryBufferLengths``; numpy arrays are ``{"__binary_index": i, "dtype": ...}`` placeholders.
Client -> server frame: one plain msgpack map with a ``type``.

:class:`ViewerClient` connects like viser's own client (subprotocol ``viser-v<version>``, a
first ``ViewerCameraMessage``) with the console's session cookie.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import msgpack
import numpy as np
import viser
import zstandard
from websockets.asyncio.client import ClientConnection, connect
from websockets.typing import Subprotocol

from controller.protocol import TELEMETRY_CHANNELS

__all__ = [
    "Frame",
    "ViewerClient",
    "decode_frame",
    "encode_client_message",
    "live_telemetry",
    "z_angle",
]

_ZSTD = zstandard.ZstdDecompressor()


@dataclass
class Frame:
    """One decoded server frame: its messages, the server's send timestamp (s, monotonic) and
    the local receipt time (s, monotonic)."""

    messages: list[dict[str, Any]]
    sent: float
    received: float
    size: int = 0
    buffers: list[np.ndarray] = field(default_factory=list)


def _resolve(obj: Any, buffers: list[np.ndarray]) -> Any:
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj:
            return buffers[int(obj["__binary_index"])].view(np.dtype(obj["dtype"]))
        return {k: _resolve(v, buffers) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_resolve(v, buffers) for v in obj]
    return obj


def decode_frame(data: bytes, received: float | None = None) -> Frame:
    """Decode a viser server -> client frame (see the module doc)."""
    raw_len = int.from_bytes(data[0:8], "little")
    comp_len = int.from_bytes(data[8:16], "little")
    inner = _ZSTD.decompress(data[16 : 16 + comp_len], max_output_size=raw_len)
    obj = msgpack.unpackb(inner, raw=False, strict_map_key=False)
    offset = 16 + comp_len
    buffers = []
    for n in obj.get("binaryBufferLengths") or ():
        offset += (8 - offset % 8) % 8
        buffers.append(np.frombuffer(data, dtype=np.uint8, count=int(n), offset=offset))
        offset += int(n)
    messages = [_resolve(m, buffers) for m in obj.get("messages") or ()]
    return Frame(
        messages=messages,
        sent=float(obj.get("timestampSec", 0.0)),
        received=time.monotonic() if received is None else received,
        size=len(data),
        buffers=buffers,
    )


def encode_client_message(msg: dict[str, Any]) -> bytes:
    """A client -> server frame (``msg`` must carry its ``type``)."""
    data: bytes = msgpack.packb(msg, use_bin_type=True)
    return data


def z_angle(wxyz: Sequence[float]) -> float:
    """The rotation angle about +z of a unit quaternion (w, x, y, z), rad in (-pi, pi]."""
    w, _, _, z = (float(v) for v in wxyz)
    a = 2.0 * math.atan2(z, w)
    return (a + math.pi) % (2 * math.pi) - math.pi


def camera_message() -> dict[str, Any]:
    """The ``ViewerCameraMessage`` a browser sends first (a 1280 x 800 view)."""
    return {
        "type": "ViewerCameraMessage",
        "wxyz": (1.0, 0.0, 0.0, 0.0),
        "position": (0.2, 0.0, 2.4),
        "fov": math.radians(45.0),
        "near": 0.01,
        "far": 1000.0,
        "image_height": 800,
        "image_width": 1280,
        "look_at": (0.2, 0.0, 0.0),
        "up_direction": (0.0, 1.0, 0.0),
    }


class ViewerClient:
    """A Python viewer through the console's proxy (``url`` ws://.../viewer, ``cookie`` the
    ``Cookie`` header value)."""

    def __init__(self, url: str, cookie: str | None, origin: str | None = None) -> None:
        self.url, self.cookie, self.origin = url, cookie, origin
        self.ws: ClientConnection | None = None
        self.subprotocol: str | None = None

    async def __aenter__(self) -> ViewerClient:
        headers = {"Cookie": self.cookie} if self.cookie else {}
        if self.origin:
            headers["Origin"] = self.origin
        self.ws = await connect(
            self.url,
            subprotocols=[Subprotocol(f"viser-v{viser.__version__}")],
            additional_headers=headers,
            max_size=None,
            compression=None,
            open_timeout=10,
        )
        self.subprotocol = self.ws.subprotocol
        await self.send(camera_message())
        return self

    async def __aexit__(self, *exc: object) -> None:
        if self.ws is not None:
            await self.ws.close()

    async def send(self, msg: dict[str, Any]) -> None:
        assert self.ws is not None
        await self.ws.send(encode_client_message(msg))

    async def frame(self, timeout: float = 10.0) -> Frame:
        assert self.ws is not None
        data = await asyncio.wait_for(self.ws.recv(), timeout)
        if not isinstance(data, bytes):
            raise ValueError("viser sends binary frames only")
        return decode_frame(data)

    async def replay(self, timeout: float = 10.0) -> list[Frame]:
        """The frames of the initial scene replay, through viser's ``ReplayDoneMessage``."""
        frames = []
        while True:
            f = await self.frame(timeout)
            frames.append(f)
            if any(m.get("type") == "ReplayDoneMessage" for m in f.messages):
                return frames


def live_telemetry(
    robot_id: str,
    session_id: str,
    seq: Sequence[int],
    t: Sequence[float],
    q: Sequence[tuple[float, float]],
    q_ref: Sequence[tuple[float, float]] | None = None,
    state: int = 2,
) -> dict[str, Any]:
    """A bus ``telemetry`` message as the link publishes it (``backend.link.connection``:
    decimated samples, SI, ``None`` = not measured); unused channels are ``None``."""
    n = len(t)
    ref = q_ref if q_ref is not None else q
    chans: dict[str, list[float | None]] = {
        name: [None] * n for name in TELEMETRY_CHANNELS if name not in ("t",)
    }
    chans["q_shoulder"] = [float(a) for a, _ in q]
    chans["q_elbow"] = [float(b) for _, b in q]
    chans["q_ref_shoulder"] = [float(a) for a, _ in ref]
    chans["q_ref_elbow"] = [float(b) for _, b in ref]
    chans["state"] = [float(state)] * n
    return {
        "type": "telemetry",
        "robot_id": robot_id,
        "session_id": session_id,
        "seq": list(seq),
        "t": [float(x) for x in t],
        "channels": chans,
    }
