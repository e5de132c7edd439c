"""Settings of the controller's link to the console server (all times in seconds).

The robot PC's side of the wire: where the server is, who this robot is, how it reconnects and
how often it reports. The figures that the safety case depends on (the heartbeat watchdog of
200 ms, the stop policy) are NOT here: they are the runtime's (controller.runtime.safety,
docs/safety.md), so a link setting can never weaken them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from urllib.parse import urlsplit, urlunsplit

from controller.protocol import MAX_MESSAGE_BYTES

__all__ = ["LINK_PATH", "LinkConfig", "link_url"]

#: The server's WebSocket endpoint for controllers (backend/link/router.py).
LINK_PATH = "/api/v1/robots/link"


def link_url(server: str) -> str:
    """The WebSocket URL of the robot link for ``server``.

    ``ws://`` / ``wss://`` URLs with a path are used as given; ``http://`` / ``https://`` become
    ``ws://`` / ``wss://``; a URL without a path (or ``/``) gets :data:`LINK_PATH`. Raises
    ValueError naming the URL for any other scheme or a missing host.
    """
    parts = urlsplit(server.strip())
    scheme = {"http": "ws", "https": "wss", "ws": "ws", "wss": "wss"}.get(parts.scheme.lower())
    if scheme is None:
        raise ValueError(
            f"server URL {server!r}: scheme must be ws, wss, http or https, not {parts.scheme!r}"
        )
    if not parts.hostname:
        raise ValueError(f"server URL {server!r} has no host")
    path = parts.path if parts.path not in ("", "/") else LINK_PATH
    return urlunsplit((scheme, parts.netloc, path, parts.query, ""))


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """How the controller talks to the server.

    server: the server URL (see :func:`link_url`); robot_id: the robot's serial or UUID as the
    console knows it; token: the per-robot token sent as ``Authorization: Bearer`` on the
    WebSocket upgrade; ca_file: PEM bundle to verify a ``wss://`` server with (None: the
    system's trust store; verification is always on). robot_config_version: what Hello
    reports; None (the default) reports the ``config_version`` of the robot file the controller
    runs on, the one identifier the console's robot record holds (``pneumarm-2022`` for the
    packaged description). Set it only to override the file.

    backoff_initial / backoff_max: reconnect delays (exponential, full jitter, forever).
    open_timeout: TCP + TLS + WebSocket + Hello/Welcome handshake budget per attempt.
    link_timeout: no valid message from the server for this long closes the connection and
    reconnects (the runtime's own 200 ms watchdog has already stopped the arm by then).
    batch_interval: telemetry batching period; state_interval: periodic StateMsg period.
    max_batch_samples: most samples per TelemetryBatch. command_max_age: a motion-enabling
    command (arm, start, resume, rearm) issued longer ago than this is refused as stale.
    max_errors within error_window: so many rejected server messages close the link.
    resend_after: unacknowledged telemetry without ack progress for this long is sent again.
    """

    server: str
    robot_id: str
    token: str
    ca_file: str | None = None
    robot_config_version: str | None = None
    software_version: str = "0.1.0"
    backoff_initial: float = 0.1
    backoff_max: float = 5.0
    open_timeout: float = 5.0
    link_timeout: float = 1.0
    batch_interval: float = 0.1
    state_interval: float = 0.2
    max_batch_samples: int = 1000
    command_max_age: float = 10.0
    max_frame_bytes: int = MAX_MESSAGE_BYTES
    max_errors: int = 50
    error_window: float = 10.0
    resend_after: float = 5.0

    def __post_init__(self) -> None:
        link_url(self.server)  # raises for a bad URL
        if not self.robot_id.strip() or len(self.robot_id) > 64:
            raise ValueError(f"robot_id must be 1..64 characters, got {self.robot_id!r}")
        if not self.token.strip():
            raise ValueError("token is empty: pass --token or set PNEUMARM_ROBOT_TOKEN")
        for name in (
            "backoff_initial",
            "backoff_max",
            "open_timeout",
            "link_timeout",
            "batch_interval",
            "state_interval",
            "command_max_age",
            "error_window",
            "resend_after",
        ):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ValueError(f"link config {name} must be a positive finite number, got {v!r}")
        if self.backoff_max < self.backoff_initial:
            raise ValueError("link config backoff_max must be >= backoff_initial")
        if not 1 <= self.max_batch_samples <= 5000:
            raise ValueError(
                f"link config max_batch_samples must be in [1, 5000], got {self.max_batch_samples}"
            )
        if self.max_frame_bytes < 1024 or self.max_errors < 1:
            raise ValueError("link config max_frame_bytes must be >= 1024 and max_errors >= 1")

    @property
    def url(self) -> str:
        """The WebSocket URL (ws:// or wss://)."""
        return link_url(self.server)
