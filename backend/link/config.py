"""Settings of the robot link (env prefix ``PNEUMARM_LINK_``); tests pass their own.

Two heartbeat figures are told to the controller in ``Welcome``: it sends a heartbeat every
``heartbeat_interval_s`` and treats ``heartbeat_timeout_s`` of silence from the server as a
lost link (the controller's protective stop must happen within 200 ms, so these are short).
The server itself declares a controller dead after ``offline_timeout_s`` of silence (any
message counts); it must stay below 2 s (issue 5) and above the heartbeat timeout so that a
busy machine does not abort sessions for a late packet.
"""

from __future__ import annotations

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["LinkSettings"]


class LinkSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="PNEUMARM_LINK_", extra="ignore")

    heartbeat_interval_s: float = Field(default=0.05, gt=0, le=10)
    heartbeat_timeout_s: float = Field(default=0.2, gt=0, le=30)
    offline_timeout_s: float = Field(default=1.0, gt=0, le=30)
    hello_timeout_s: float = Field(default=5.0, gt=0)
    command_timeout_s: float = Field(default=2.0, gt=0, le=30)
    max_frame_bytes: int = Field(default=4 * 1024 * 1024, ge=1024)
    # abuse: more than this many rejected messages within error_window_s closes the link
    max_errors: int = Field(default=50, ge=1)
    error_window_s: float = Field(default=10.0, gt=0)
    # live telemetry on the bus, samples per second per robot (the 3D view shows them all;
    # the consoles' charts get PNEUMARM_LIVE_CHART_HZ of them, backend/live/router.py)
    live_rate_hz: float = Field(default=50.0, gt=0, le=1000)
    # ingest: most samples written in one transaction (group commit of queued batches)
    ingest_group_samples: int = Field(default=50_000, ge=1)
    # ingest: after a batch arrives, wait this long for the robot's next ones to join its
    # transaction (a controller sends every 0.1 s; each transaction has a fixed cost, so 5
    # batches in one cost about a third of the CPU per sample of 5 alone, benchmarks/ingest.py).
    # Acks come this much later; the controller keeps the samples spooled until then. Must stay
    # well below the controllers' resend_after (5 s).
    ingest_gather_s: float = Field(default=0.5, ge=0, le=2.0)
    # stamp robots.last_seen_at at most this often
    seen_every_s: float = Field(default=10.0, gt=0)

    @model_validator(mode="after")
    def _ordered(self) -> LinkSettings:
        if self.heartbeat_timeout_s <= self.heartbeat_interval_s:
            raise ValueError("heartbeat_timeout_s must exceed heartbeat_interval_s")
        if self.offline_timeout_s <= self.heartbeat_interval_s:
            raise ValueError("offline_timeout_s must exceed heartbeat_interval_s")
        return self
