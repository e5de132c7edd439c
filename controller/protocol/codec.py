"""msgpack encoding of :mod:`controller.protocol.messages`, size limits and the version handshake.

``decode`` never raises anything but :class:`ProtocolError` (a ValueError) with a ``code`` from
ErrorMsg.code and a message naming what was wrong, so a peer can answer with an error message and
carry on: malformed input never crashes either side.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import msgpack
from pydantic import TypeAdapter, ValidationError

from controller.protocol.messages import (
    PROTOCOL_VERSION,
    TELEMETRY_CHANNELS,
    ErrorMsg,
    Hello,
    Message,
    TelemetryBatch,
)

__all__ = [
    "MAX_MESSAGE_BYTES",
    "ProtocolError",
    "check_compatible",
    "decode",
    "encode",
    "pack_channels",
    "unpack_channels",
    "upgrade_spooled",
]

MAX_MESSAGE_BYTES = 4 * 1024 * 1024

_ADAPTER: TypeAdapter[Message] = TypeAdapter(Message)


class ProtocolError(ValueError):
    """A message could not be accepted; ``code`` is one of ErrorMsg.code."""

    def __init__(self, code: str, message: str) -> None:
        self.code = code
        super().__init__(message)

    def to_message(self, msg_id: int, ref_id: int | None = None) -> ErrorMsg:
        return ErrorMsg.model_validate(
            {"id": msg_id, "code": self.code, "message": str(self)[:2000], "ref_id": ref_id}
        )


def encode(msg: Message) -> bytes:
    """Serialise a message to msgpack bytes."""
    data: bytes = msgpack.packb(msg.model_dump(mode="python"), use_bin_type=True)
    if len(data) > MAX_MESSAGE_BYTES:
        raise ProtocolError(
            "oversized", f"message of {len(data)} bytes exceeds {MAX_MESSAGE_BYTES}"
        )
    return data


def decode(data: bytes | bytearray | memoryview, max_bytes: int = MAX_MESSAGE_BYTES) -> Message:
    """Parse and validate one message. Raises :class:`ProtocolError` only."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ProtocolError("malformed", "message must be binary (msgpack)")
    if len(data) > max_bytes:
        raise ProtocolError("oversized", f"message of {len(data)} bytes exceeds {max_bytes}")
    try:
        obj: Any = msgpack.unpackb(bytes(data), raw=False, strict_map_key=True)
    except Exception as exc:  # msgpack raises several unrelated types
        raise ProtocolError("malformed", f"not valid msgpack: {type(exc).__name__}") from None
    if not isinstance(obj, dict):
        raise ProtocolError("malformed", "message must be a map")
    try:
        return _ADAPTER.validate_python(obj)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first["loc"]) or "<message>"
        raise ProtocolError("malformed", f"{loc}: {first['msg']}") from None


def check_compatible(hello: Hello, local_version: int = PROTOCOL_VERSION) -> None:
    """Refuse a peer with another major protocol version, saying which versions."""
    if hello.protocol_version != local_version:
        raise ProtocolError(
            "incompatible",
            f"peer speaks protocol v{hello.protocol_version}, this side speaks v{local_version}:"
            " upgrade the older side",
        )


def _fmt(name: str, n: int) -> str:
    return f"<{n}d" if name == "t" else f"<{n}f"


def pack_channels(columns: dict[str, Sequence[float]]) -> dict[str, bytes]:
    """Channel name -> little-endian bytes of the channel's TELEMETRY_DTYPES (``t`` float64,
    the others float32); every channel of TELEMETRY_CHANNELS."""
    out: dict[str, bytes] = {}
    n = len(columns["t"])
    for name in TELEMETRY_CHANNELS:
        col = columns[name]
        if len(col) != n:
            raise ValueError(f"channel {name} has {len(col)} samples, expected {n}")
        out[name] = struct.pack(_fmt(name, n), *col)
    return out


def unpack_channels(batch: TelemetryBatch) -> dict[str, tuple[float, ...]]:
    """Inverse of :func:`pack_channels` for a validated batch."""
    n = batch.n
    return {name: struct.unpack(_fmt(name, n), data) for name, data in batch.channels.items()}


def upgrade_spooled(payload: bytes) -> bytes:
    """A spooled telemetry frame in the current protocol: a v1 frame (``t`` as float32, written
    before an upgrade and not yet acknowledged) gets its ``t`` widened to float64 (the values
    are kept as they were: the precision float32 lost is not recovered). Anything else,
    including undecodable bytes, is returned unchanged (the server judges it)."""
    try:
        obj: Any = msgpack.unpackb(payload, raw=False, strict_map_key=True)
        if obj.get("type") != "telemetry" or not isinstance(obj.get("channels"), dict):
            return payload
        chans: dict[str, Any] = obj["channels"]
        n = int(obj["n"])
        t = chans.get("t")
        if not isinstance(t, bytes) or n < 1 or len(t) != 4 * n:
            return payload
        chans["t"] = struct.pack(f"<{n}d", *struct.unpack(f"<{n}f", t))
        out: bytes = msgpack.packb(obj, use_bin_type=True)
        return out
    except Exception:  # not ours to judge here
        return payload
