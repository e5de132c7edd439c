"""Settings of the 3D view (env prefix ``PNEUMARM_VIZ_``); tests pass their own through
``app.state.viz_settings``."""

from __future__ import annotations

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

__all__ = ["VizSettings"]


class VizSettings(BaseSettings):
    """Figures of the live view. Times in s, rates in Hz."""

    model_config = SettingsConfigDict(env_prefix="PNEUMARM_VIZ_", extra="ignore")

    # the actual end-effector trail shows the last trail_s seconds of samples
    trail_s: float = Field(default=5.0, gt=0, le=120)
    # the trail and the error text are re-sent at most this often (the pose goes at up to 60 Hz)
    trail_hz: float = Field(default=10.0, gt=0, le=60)
    # the tracking-error text changes at most this often (text re-rasterises in the browser)
    error_hz: float = Field(default=2.0, gt=0, le=60)
    # a pose is sent at most this often (viser itself windows its frames at 60 Hz)
    max_pose_hz: float = Field(default=60.0, gt=0, le=240)
    # a telemetry batch whose samples span more than this is squeezed into it when paced out
    max_pace_span_s: float = Field(default=0.3, gt=0, le=5)
    # state reports move the arm only when no telemetry came for this long (idle robot)
    state_pose_after_s: float = Field(default=0.5, gt=0)
    # joint grid of the drawn reachable workspace (the issue asks for 5 deg)
    workspace_step_deg: float = Field(default=5.0, ge=1, le=30)
    # a robot's server stops this long after its last viewer left (and no playback runs)
    idle_stop_s: float = Field(default=300.0, gt=0)
    # at most this many robots' servers at once in one process (each is a thread + a socket)
    max_servers: int = Field(default=64, ge=1)
    # a viewer's login session is re-checked this often (a logout ends the view)
    recheck_s: float = Field(default=30.0, gt=0)
    # client -> server frames larger than this are dropped (GUI and camera messages are tiny)
    max_client_frame_bytes: int = Field(default=256 * 1024, ge=1024)
    # playback ticks (ghost arm) per second while playing
    playback_hz: float = Field(default=30.0, gt=0, le=60)
