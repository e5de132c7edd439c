"""Liveness of a robot link: the server's heartbeats, the silence watchdog, and what happens
when a controller is gone.

- :func:`heartbeats`: a ``Heartbeat`` to the controller every ``heartbeat_interval_s`` (the
  controller treats ``heartbeat_timeout_s`` without any message from the server as a lost link
  and performs its protective stop; both figures are announced in ``Welcome``).
- :func:`watchdog`: any message from the controller counts as a sign of life
  (``RobotConnection.last_rx``); after ``offline_timeout_s`` of silence the link is declared
  dead even though the TCP connection may look open (a frozen process, a pulled cable). A
  killed process (``kill -9``) usually closes its TCP connection at once, which ends the
  receive loop directly; either way the link's cleanup runs :func:`go_offline`.
- :func:`go_offline`: the robot becomes ``offline`` and its running or paused session is
  aborted with a high-priority alarm event (:func:`backend.link.mapping.robot_offline`);
  everything received is already stored (the ingest queue is drained first); the consoles get
  the alarm through the live bus.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import time

from backend.link.hub import LinkService, RobotConnection
from backend.link.mapping import RobotRef, robot_offline
from controller.protocol import Heartbeat

__all__ = ["go_offline", "heartbeats", "watchdog"]

log = logging.getLogger("pneumarm.link")


async def heartbeats(conn: RobotConnection, interval: float) -> None:
    """Send heartbeats until the link closes (returns when a send fails)."""
    seq = 0
    while not conn.closed:
        try:
            await conn.send(Heartbeat(id=conn.next_id(), seq=seq, t_sent=time.monotonic()))
        except ConnectionError:
            return
        seq += 1
        await asyncio.sleep(interval)


async def watchdog(conn: RobotConnection, timeout: float) -> str:
    """Return (with the reason) once the controller has been silent for ``timeout`` s."""
    step = max(0.01, min(0.1, timeout / 5))
    while True:
        silent = time.monotonic() - conn.last_rx
        if silent > timeout:
            return f"no message from the controller for {silent:.2f} s (timeout {timeout:g} s)"
        await asyncio.sleep(step)


async def go_offline(link: LinkService, robot: RobotRef, reason: str) -> None:
    """Mark the robot offline, abort its session, and tell the consoles (never raises)."""
    try:
        live = await link.run_write(robot_offline, link.database, robot, reason)
    except Exception:
        log.exception("could not record robot %s offline", robot.serial)
        live = [{"type": "link", "robot_id": str(robot.id), "online": False, "reason": reason}]
    for msg in live:
        with contextlib.suppress(Exception):
            await link.bus.publish(str(robot.id), msg)
