"""Protocol-level simulated robots for the server's load test: many robots in ONE process.

``pneumarm controller --sim`` costs about 12 % of a core per robot at 500 Hz (the twin, the
runtime and its link; measured with ``ps`` during ``benchmarks.soak``), so 20 of them need more
than this machine's 2 cores before the server gets any. What issue 5's load test judges is the
SERVER under the traffic of 20 robots at full rate; :class:`ProtocolRobot` produces exactly that
traffic with a fraction of the CPU:

- the real handshake (``Hello`` with the robot's token and config version, ``Welcome``),
  heartbeats both ways at the server's interval, a ``StateMsg`` on every change;
- every ``Job`` is planned with the controller's own planner (:func:`controller.link.jobs.
  runtime_job`) for its duration, and refused with the planner's reasons like a controller
  (once per distinct exercise: all robots share the process);
- commands follow the console-facing part of the runtime's state table (arm, start, pause,
  resume, stop, estop, rearm) and are acknowledged;
- from the first ``running`` until back in ``idle`` it records 500 samples per second of every
  telemetry channel (a smooth waveform, float32, ``t`` float64: the wire format of protocol v2)
  and sends them in batches every 0.1 s, keeps each batch until the server acknowledges
  ``through_seq``, resends what is unacknowledged after a reconnect (announced in ``Hello``
  as spool status), and reports ``idle`` when the job's planned duration has run (the console
  marks the session completed);
- on SIGTERM it waits (up to 30 s) for the last acknowledgements and writes, per robot, the
  controller's own log line ``telemetry of session S: N samples recorded`` to
  ``controller-NN.log``: the soak counts stored samples against it exactly as for real
  controllers.

What it does NOT do: run a twin, a controller or a safety supervisor (no protective stops, no
loop overruns). The load figures with real controllers are the soak's ``--robot-kind twin``.

``python -m benchmarks.protocol_robots --server ws://HOST:PORT --robots FILE --log-dir DIR``
(FILE: JSON list of ``{"index", "serial", "token"}``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import math
import signal
from pathlib import Path
from typing import Any

import numpy as np

from backend.link.fake_robot import FakeRobot
from controller.protocol import (
    TELEMETRY_CHANNELS,
    Ack,
    Command,
    ErrorMsg,
    Heartbeat,
    Job,
    SpoolStatus,
    TelemetryBatch,
    decode,
)

__all__ = ["ProtocolRobot", "run_robots", "waveform"]

RATE_HZ = 500.0
BATCH_S = 0.1
DRAIN_S = 30.0  # at SIGTERM: how long a robot waits for the acknowledgement of what it sent
TEMPLATE = 15_000  # samples of the waveform (30 s at 500 Hz), a multiple of every batch size

_PLANS: dict[str, float | str] = {}  # exercise -> planned duration (s) or the refusal
_RECORDING = ("running", "paused", "holding", "estopped", "armed")


def waveform(seed: int, n: int = TEMPLATE) -> np.ndarray:
    """(channels - 1, n) float32: a smooth, slightly noisy arm motion for every channel but t."""
    rng = np.random.default_rng(seed)
    x = np.arange(n) / RATE_HZ * (2 * math.pi / 10.0)
    rows = []
    for k, name in enumerate(TELEMETRY_CHANNELS[1:]):
        if name.startswith("p_"):
            v = 1.5e5 + 4e4 * np.sin(x + k) + rng.normal(0, 300.0, n)
        elif name == "state":
            v = np.full(n, 2.0)
        elif name == "safety":
            v = np.zeros(n)
        elif name.startswith("u_"):
            v = np.clip(0.6 * np.sin(x + k) + rng.normal(0, 0.02, n), -1, 1)
        else:
            v = 0.5 * np.sin(x + 0.3 * k) + rng.normal(0, 5e-4, n)
        rows.append(v)
    return np.asarray(rows, dtype="<f4")


class ProtocolRobot(FakeRobot):
    """One robot of the load (see the module doc)."""

    def __init__(self, url: str, token: str, serial: str, index: int, log: Path) -> None:
        super().__init__(url, token, serial)
        self.index = index
        self.log = log
        self.wave = waveform(index)
        self.duration = 0.0
        self.run_time = 0.0  # s spent in running for the current job
        self.recording: str | None = None  # session being recorded
        self.next_seq: dict[str, int] = {}
        self.unacked: dict[int, TelemetryBatch] = {}
        self.recorded: dict[str, int] = {}
        self.connects = 0
        self.refused_jobs = 0
        self._pending = 0.0  # samples due but not yet sent (fraction carried)

    # ------------------------------------------------------------------ the link
    async def _reader(self) -> None:  # no message history: it would grow for the whole run
        try:
            async for frame in self._ws:
                msg = decode(frame)
                if isinstance(msg, Heartbeat):
                    self.heartbeats_received += 1
                elif isinstance(msg, Ack) and msg.through_seq is not None:
                    self._acked(msg)
                elif isinstance(msg, Job | Command):
                    await self._answer(msg)
        except Exception:
            pass
        finally:
            self.close_code = self._ws.close_code

    def _acked(self, ack: Ack) -> None:
        b = self.unacked.get(ack.ref_id)
        if b is None:
            return
        through = int(ack.through_seq or -1)
        for k in [k for k, x in self.unacked.items() if x.session_id == b.session_id]:
            x = self.unacked[k]
            if x.seq_start + x.n - 1 <= through:
                del self.unacked[k]

    async def _answer(self, msg: Job | Command) -> None:
        if isinstance(msg, Job):
            from controller.link.jobs import JobRejected, runtime_job
            from controller.model.params import default_robot

            # one plan per distinct exercise (the soak runs one exercise on every robot): the
            # planner is CPU-heavy, and 20 robots planning at once in ONE process would delay
            # the acks by seconds, which a real controller (its own process) does not
            key = json.dumps(
                [msg.trajectory, msg.timing, msg.mode, msg.envelope.model_dump(),
                 msg.patient.model_dump() if msg.patient else None], sort_keys=True
            )  # fmt: skip
            plan = _PLANS.get(key)
            if plan is None:
                try:
                    prepared = await asyncio.to_thread(
                        runtime_job, msg, default_robot(), issued_at=None
                    )
                    plan = _PLANS[key] = prepared.duration
                except JobRejected as exc:
                    plan = _PLANS[key] = "; ".join(exc.reasons)[:500]
            if isinstance(plan, str):
                self.refused_jobs += 1
                await self.send(
                    ErrorMsg(id=self.next_id(), code="rejected", message=plan, ref_id=msg.id)
                )
                return
            self.duration = plan
            self.run_time = 0.0
        was = self.state
        await super()._answer(msg)
        if self.state == "running" and was != "running" and self.session_id:
            self.recording = self.session_id
        if self.state == "idle" and was != "idle":
            self._flush_due()
            self.recording = None

    # ------------------------------------------------------------------ telemetry
    def _batch(self, sid: str, n: int) -> TelemetryBatch:
        seq = self.next_seq.get(sid, 0)
        self.next_seq[sid] = seq + n
        self.recorded[sid] = seq + n
        idx = np.arange(seq, seq + n) % TEMPLATE
        cols = self.wave[:, idx]
        channels = {name: cols[k].tobytes() for k, name in enumerate(TELEMETRY_CHANNELS[1:])}
        channels["t"] = (np.arange(seq, seq + n, dtype="<f8") / RATE_HZ).tobytes()
        b = TelemetryBatch(id=self.next_id(), session_id=sid, seq_start=seq, n=n, channels=channels)
        self.unacked[b.id] = b
        return b

    def _flush_due(self) -> None:
        """Queue the samples due so far (the last tick of a recording included)."""
        n = int(self._pending)
        if self.recording and n > 0:
            self._pending -= n
            self._outbox.append(self._batch(self.recording, n))

    async def tick(self, dt: float) -> None:
        """One batch period: record, finish the job when its time has run, send."""
        if self.recording and self.state in _RECORDING:
            self._pending += dt * RATE_HZ
            if self.state == "running":
                self.run_time += dt
        self._flush_due()
        if self.recording and self.state == "running" and self.run_time >= self.duration > 0:
            self.recording = None
            self.duration = 0.0
            await self.report("idle")
        while self._outbox and self._ws is not None and self.close_code is None:
            b = self._outbox.pop(0)
            try:
                await self.send(b)
            except Exception:
                break  # unacked: resent after the reconnect

    # ------------------------------------------------------------------ lifetime
    async def live(self, stop: asyncio.Event) -> None:
        """Connect, run, reconnect after a loss (resending what is not acknowledged)."""
        self._outbox: list[TelemetryBatch] = []
        while not stop.is_set():
            self.spool = tuple(self._spool_status())
            self.close_code = None
            try:
                res = await self.connect()
            except Exception:
                await asyncio.sleep(1.0)
                continue
            if isinstance(res, ErrorMsg):
                await asyncio.sleep(1.0)
                continue
            self.connects += 1
            self._outbox = sorted(self.unacked.values(), key=lambda b: (b.session_id, b.seq_start))
            period = BATCH_S
            loop = asyncio.get_running_loop()
            nxt = loop.time()
            while not stop.is_set() and self.close_code is None:
                nxt += period
                await asyncio.sleep(max(0.0, nxt - loop.time()))
                await self.tick(period)
            if stop.is_set():  # keep reading (acks) and beating until delivered, then leave
                deadline = loop.time() + DRAIN_S
                while self.unacked and self.close_code is None and loop.time() < deadline:
                    await asyncio.sleep(0.1)
                return
            for t in self._tasks:
                t.cancel()
            await asyncio.sleep(1.0)

    def _spool_status(self) -> list[SpoolStatus]:
        first: dict[str, tuple[int, int]] = {}
        for b in self.unacked.values():
            lo, hi = first.get(b.session_id, (b.seq_start, b.seq_start + b.n - 1))
            first[b.session_id] = (min(lo, b.seq_start), max(hi, b.seq_start + b.n - 1))
        return [
            SpoolStatus(session_id=s, first_unacked_seq=a, last_seq=z)
            for s, (a, z) in first.items()
        ]

    def write_log(self) -> None:
        with self.log.open("a") as f:
            for sid, n in self.recorded.items():
                f.write(f"telemetry of session {sid}: {n} samples recorded\n")
            f.write(
                f"protocol robot {self.robot_id}: {self.connects} connects, "
                f"{len(self.unacked)} batches unacknowledged at exit, "
                f"{self.refused_jobs} jobs refused\n"
            )


async def run_robots(server: str, robots: list[dict[str, Any]], log_dir: Path) -> int:
    """Run every robot until SIGTERM/SIGINT; returns the batches left unacknowledged."""
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    url = server.rstrip("/") + "/api/v1/robots/link"
    bots = [
        ProtocolRobot(url, r["token"], r["serial"], int(r["index"]),
                      log_dir / f"controller-{int(r['index']) + 1:02d}.log")
        for r in robots
    ]  # fmt: skip
    tasks = [asyncio.create_task(b.live(stop)) for b in bots]
    await stop.wait()
    await asyncio.wait(tasks, timeout=DRAIN_S + 5.0)  # each robot waits for its last acks
    for b in bots:  # the record first: closing 20 links may take a while on a busy server
        b.write_log()
    for t in tasks:
        t.cancel()
    with contextlib.suppress(Exception):
        await asyncio.wait_for(asyncio.gather(*(b.close() for b in bots)), 10.0)
    return sum(len(b.unacked) for b in bots)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--server", required=True, help="ws://HOST:PORT of the console server")
    p.add_argument("--robots", required=True, type=Path, help="JSON list of index/serial/token")
    p.add_argument("--log-dir", required=True, type=Path)
    a = p.parse_args(argv)
    robots = json.loads(a.robots.read_text())
    left = asyncio.run(run_robots(a.server, robots, a.log_dir))
    raise SystemExit(1 if left else 0)


if __name__ == "__main__":
    main()
