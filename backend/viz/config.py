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
    # the trail and the error text are re-sent at most this often (the pose goes at pose_hz)
    trail_hz: float = Field(default=10.0, gt=0, le=60)
    # the tracking-error text changes at most this often (text re-rasterises in the browser)
    error_hz: float = Field(default=2.0, gt=0, le=60)
    # pose frames per second per robot, at most (PNEUMARM_VIZ_POSE_HZ), on a fixed grid: each
    # frame shows the newest due sample (older ones are coalesced into the trail, never
    # queued). The bus carries PNEUMARM_LINK_LIVE_RATE_HZ (50) samples/s: the real ceiling.
    pose_hz: float = Field(default=50.0, gt=0, le=120)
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
    # viser -> browser frames the proxy buffers per viewer (about 3 s at viser's 60 frames/s)
    # or bytes, whichever is reached first; a viewer that falls further behind is disconnected
    # (close 1013: viser's client reconnects and gets the current scene) instead of growing a
    # backlog in the console process
    viewer_queue_frames: int = Field(default=180, ge=8)
    viewer_queue_bytes: int = Field(default=32 * 1024 * 1024, ge=1024 * 1024)
    # pay the view's first-use costs (a throwaway viser server, scene, viewer, feed tick) once
    # per process at start-up, before any robot link connects (PNEUMARM_VIZ_PREWARM)
    prewarm: bool = True
    # playback ticks (ghost arm) per second while playing
    playback_hz: float = Field(default=30.0, gt=0, le=60)
