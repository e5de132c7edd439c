"""Ingest: sustained robot telemetry into SQLite through the link's ingest path, and a 30 min
session fetched downsampled for plotting.

Path measured: msgpack frame -> ``controller.protocol.decode`` -> ``backend.link.ingest.Ingestor``
(queue, group commit: ``store_batch`` of the telemetry service in a worker thread, ONE commit)
-> ``Ack(through_seq)`` handed to the link's sender. The WebSocket itself is not in the loop
(the frames are pre-encoded in memory). Several robots (one running session each) send 500 Hz
telemetry in batches of :data:`BATCH` samples as fast as the path accepts them; the clock runs
from the first frame to the last ack. The samples are :func:`backend.telemetry.synthetic
.synthetic_session` (realistic noise: 14-bit angles, pressure transducer noise, loop jitter)
in the wire's dtypes (``t`` float64, the other channels float32; protocol v2).

Metrics: ``samples_per_s``; ``bytes_per_sample`` = stored chunk bytes / stored samples (the
encoded blobs plus their plotting summaries; ``db_bytes_per_sample`` adds SQLite's pages,
indexes and free space); ``lost`` = samples sent - samples stored (must be 0);
``fetch_30min_ms`` = median time of ``query_window`` over a 30 min 500 Hz session (900,000
samples), 4 plot channels, 2000 points each: a window that long is read from the chunks'
per-bucket min/max summaries (``backend.telemetry.summary``, written at ingest) and reduced by
LTTB; only the two end chunks are decoded. No peer: no other open project ingests this robot's
telemetry.

Small batches (``small_*``): the link's real pattern at the 20-robot load of issues 5/9. Each
controller sends a batch of :data:`SMALL_BATCH` samples every 0.1 s and a link's ingest waits
``ingest_gather_s`` (link settings, 0.5 s) after a batch for the next ones, so one
``store_group`` (one transaction) takes gather_s / 0.1 s batches of each robot. Reproduced in
lockstep rounds, without the wait: every robot submits that many batches, then the round waits
for every robot's acks (the robots' workers run concurrently in threads, as in the server).
``small_ungrouped_cpu_s_per_1e6``: the same with one batch per transaction (no gather, as
before the window). ``small_cpu_s_per_1e6`` = CPU seconds of this process (all threads: frame
decode, ingest, SQLite) per million samples; ``small_samples_per_s`` the rate over the rounds'
wall time; ``small_bytes_per_sample`` the stored bytes afterwards; ``small_lost`` must be 0.
``python -m benchmarks.ingest --small [--robots N --seconds S]`` runs only this phase.
"""

from __future__ import annotations

import asyncio
import statistics
import tempfile
import time
import uuid
from pathlib import Path
from typing import Any

import numpy as np

NAME = "ingest"
BATCH = 100  # samples per TelemetryBatch (0.2 s at 500 Hz)
SMALL_BATCH = 50  # what a controller sends every 0.1 s at 500 Hz
RATE = 500.0


def _setup(url: str, robots: int) -> tuple[Any, list[tuple[Any, uuid.UUID]]]:
    """Clinic, robots, patients, an exercise and one running session per robot."""
    from backend.core.db import Database
    from backend.core.migrate import upgrade
    from backend.core.security import Principal, make_password_hasher
    from backend.core.settings import Settings
    from backend.exercises.schemas import ExerciseCreate
    from backend.exercises.service import create_exercise
    from backend.link.mapping import RobotRef
    from backend.patients.schemas import PatientCreate
    from backend.patients.service import create_patient
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot
    from backend.sessions.schemas import SessionCreate
    from backend.sessions.service import Actor, apply_action, create_session
    from backend.users.schemas import UserCreate
    from backend.users.service import create_user, get_or_create_clinic

    upgrade(url)
    database = Database(url)
    hasher = make_password_hasher(Settings(mode="dev", argon2_time_cost=1, argon2_memory_kib=64))
    out = []
    with database.writer() as db:
        clinic = get_or_create_clinic(db, "Bench Clinic")
        user = create_user(
            db,
            hasher,
            clinic.id,
            UserCreate(
                email="bench@bench.example",
                full_name="Bench",
                role="admin",
                password="bench-password-123",
            ),
        )
        who = Principal(kind="user", id=user.id, clinic_id=clinic.id, label="bench", role="admin")
        from benchmarks.link_fixtures import EXERCISE, PATIENT

        ex, _ = create_exercise(db, who, ExerciseCreate.model_validate(EXERCISE), None)
        for k in range(robots):
            robot, _ = create_robot(db, clinic.id, RobotCreate(serial=f"BENCH-{k}"))
            p = create_patient(
                db, who, PatientCreate.model_validate({**PATIENT, "identifier": f"B-{k}"}), None
            )
            s, _ = create_session(
                db, who, SessionCreate(patient_id=p.id, exercise_id=ex.id, robot_id=robot.id), None
            )
            apply_action(db, Actor.of(who), s.id, "start", None)
            out.append((RobotRef(robot.id, clinic.id, robot.serial), s.id))
        db.commit()
    return database, out


def _frames(
    session_id: uuid.UUID, seconds: float, seed: int, batch: int = BATCH
) -> tuple[list[bytes], int]:
    from backend.telemetry.synthetic import synthetic_session
    from controller.protocol import TELEMETRY_CHANNELS, TELEMETRY_DTYPES, TelemetryBatch, encode

    block = synthetic_session(seconds, RATE, seed=seed)
    cols = {"t": block.t, **block.values}
    frames = []
    for k in range(0, block.n, batch):
        n = min(batch, block.n - k)
        ch = {
            name: np.ascontiguousarray(cols[name][k : k + n], TELEMETRY_DTYPES[name]).tobytes()
            for name in TELEMETRY_CHANNELS
        }
        frames.append(
            encode(
                TelemetryBatch(id=k + 1, session_id=str(session_id), seq_start=k, n=n, channels=ch)
            )
        )
    return frames, block.n


async def _ingest(
    database: Any, robots: list[tuple[Any, uuid.UUID]], frames: list[list[bytes]]
) -> tuple[float, int, int]:
    import anyio

    from backend.link.ingest import Ingestor
    from controller.protocol import Ack, decode

    acked = [0]
    done = asyncio.Event()
    expected = sum(len(f) for f in frames)

    async def send(build: Any) -> None:
        msg = build(0)
        if isinstance(msg, Ack):
            acked[0] += 1
            if acked[0] == expected:
                done.set()

    async def run_db(fn: Any, *a: Any) -> Any:
        return await anyio.to_thread.run_sync(fn, *a)

    ingestors = [Ingestor(database, ref, send, run_db) for ref, _ in robots]
    workers = [asyncio.create_task(i.run()) for i in ingestors]
    t0 = time.perf_counter()
    for k in range(max(len(f) for f in frames)):  # the robots interleave their batches
        for ing, fr in zip(ingestors, frames, strict=True):
            if k < len(fr):
                ing.submit(decode(fr[k]))  # type: ignore[arg-type]
        if k % 50 == 0:
            await asyncio.sleep(0)  # let the workers run while frames keep coming
    await asyncio.wait_for(done.wait(), 600)
    elapsed = time.perf_counter() - t0
    for w in workers:
        w.cancel()
    return elapsed, acked[0], sum(i.samples_stored for i in ingestors)


async def _ingest_lockstep(
    database: Any,
    robots: list[tuple[Any, uuid.UUID]],
    frames: list[list[bytes]],
    per_round: int = 1,
) -> tuple[float, float, int]:
    """Round k: every robot submits its batch k, then the round waits for all their acks.
    Returns (wall s, CPU s of this process, acks)."""
    import anyio

    from backend.link.ingest import Ingestor
    from controller.protocol import Ack, decode

    acked = [0, 0]  # acks, target
    round_done = asyncio.Event()

    async def send(build: Any) -> None:
        if isinstance(build(0), Ack):
            acked[0] += 1
            if acked[0] >= acked[1]:
                round_done.set()

    async def run_db(fn: Any, *a: Any) -> Any:
        return await anyio.to_thread.run_sync(fn, *a)

    ingestors = [Ingestor(database, ref, send, run_db) for ref, _ in robots]
    workers = [asyncio.create_task(i.run()) for i in ingestors]
    c0, t0 = time.process_time(), time.perf_counter()
    for k0 in range(0, max(len(f) for f in frames), per_round):
        round_done.clear()
        for ing, fr in zip(ingestors, frames, strict=True):
            for k in range(k0, min(k0 + per_round, len(fr))):
                acked[1] += 1
                ing.submit(decode(fr[k]))  # type: ignore[arg-type]
        await asyncio.wait_for(round_done.wait(), 60)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    for w in workers:
        w.cancel()
    return wall, cpu, acked[0]


def _stored(database: Any) -> tuple[int, int]:
    """(samples, bytes of blobs and summaries) of every chunk."""
    from sqlalchemy import func, select

    from backend.models.clinical import TelemetryChunk

    with database.reader() as db:
        samples, blob = db.execute(
            select(
                func.coalesce(func.sum(TelemetryChunk.n), 0),
                func.coalesce(func.sum(func.length(TelemetryChunk.blob)), 0)
                + func.coalesce(func.sum(func.length(TelemetryChunk.summary)), 0),
            )
        ).one()
    return int(samples), int(blob)


def batches_per_transaction() -> int:
    """How many 0.1-s batches of one robot the link's ingest puts in one transaction."""
    from backend.link.config import LinkSettings

    return max(1, round(LinkSettings().ingest_gather_s / 0.1))


def run_small(robots_n: int = 20, seconds: float = 30.0, per_round: int = 1) -> dict[str, Any]:
    """The small-batch phase (see the module doc) in a fresh SQLite database, ``per_round``
    batches of each robot per transaction."""
    _warm_up()
    with tempfile.TemporaryDirectory() as tmp:
        database, robots = _setup(f"sqlite:///{Path(tmp) / 'small.db'}", robots_n)
        frames, sent = [], 0
        for k, (_, sid) in enumerate(robots):
            f, n = _frames(sid, seconds, seed=100 + k, batch=SMALL_BATCH)
            frames.append(f)
            sent += n
        wall, cpu, acks = asyncio.run(_ingest_lockstep(database, robots, frames, per_round))
        samples, blob = _stored(database)
        database.dispose()
    return {
        "small_samples_per_s": sent / wall,
        "small_cpu_s_per_1e6": cpu / sent * 1e6,
        "small_bytes_per_sample": blob / samples if samples else float("nan"),
        "small_lost": sent - samples,
        "small_samples_sent": sent,
        "small_batches_acked": acks,
        "small_robots": robots_n,
        "small_batch_samples": SMALL_BATCH,
    }


def _fetch(url: str, minutes: float, reps: int) -> dict[str, float]:
    from backend.telemetry.channels import DEFAULT_PLOT_CHANNELS
    from backend.telemetry.service import CHUNK_MAX, query_window, store_batch
    from backend.telemetry.synthetic import synthetic_session

    database, robots = _setup(url, 1)
    ref, sid = robots[0]
    block = synthetic_session(minutes * 60.0, RATE, seed=7)
    with database.writer() as db:
        for k in range(0, block.n, CHUNK_MAX):
            part = block.select((np.arange(block.n) >= k) & (np.arange(block.n) < k + CHUNK_MAX))
            store_batch(db, sid, part, clinic_id=ref.clinic_id)
        db.commit()
    times = []
    for _ in range(reps + 1):
        with database.reader() as db:
            t0 = time.perf_counter()
            w = query_window(
                db, ref.clinic_id, sid, channels=DEFAULT_PLOT_CHANNELS, max_points=2000
            )
            times.append((time.perf_counter() - t0) * 1e3)
    assert w.samples == block.n, (w.samples, block.n)
    database.dispose()
    return {"fetch_ms": statistics.median(times[1:]), "fetch_samples": float(block.n)}


def _warm_up() -> None:
    """Compile the codec's kernels once (a running server has done so long before)."""
    from backend.telemetry.codec import decode_chunk, encode_chunk
    from backend.telemetry.synthetic import synthetic_session

    decode_chunk(encode_chunk(synthetic_session(1.0, RATE)))


def run(quick: bool = False) -> dict[str, Any]:
    _warm_up()

    robots_n, seconds = (2, 10.0) if quick else (8, 120.0)
    small_robots, small_seconds = (4, 5.0) if quick else (20, 30.0)
    fetch_minutes = 2.0 if quick else 30.0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "ingest.db"
        url = f"sqlite:///{path}"
        database, robots = _setup(url, robots_n)
        frames, sent = [], 0
        for k, (_, sid) in enumerate(robots):
            f, n = _frames(sid, seconds, seed=k)
            frames.append(f)
            sent += n
        elapsed, acks, stored_new = asyncio.run(_ingest(database, robots, frames))
        samples, blob = _stored(database)
        database.dispose()
        db_bytes = path.stat().st_size + (
            path.with_name("ingest.db-wal").stat().st_size
            if path.with_name("ingest.db-wal").exists()
            else 0
        )
        fetch = _fetch(f"sqlite:///{Path(tmp) / 'fetch.db'}", fetch_minutes, 3 if quick else 7)
    per_tx = batches_per_transaction()
    small = run_small(small_robots, small_seconds, per_tx)
    ungrouped = run_small(small_robots, small_seconds, 1)
    metrics = {
        "samples_per_s": sent / elapsed,
        "bytes_per_sample": int(blob) / samples if samples else float("nan"),
        "lost": sent - samples,
        "fetch_30min_ms": fetch["fetch_ms"],
        "db_bytes_per_sample": db_bytes / samples if samples else float("nan"),
        "samples_sent": sent,
        "batches_acked": acks,
        "robots": robots_n,
        "batch_samples": BATCH,
        **small,
        "small_batches_per_transaction": per_tx,
        "small_ungrouped_cpu_s_per_1e6": ungrouped["small_cpu_s_per_1e6"],
        "small_ungrouped_bytes_per_sample": ungrouped["small_bytes_per_sample"],
    }
    notes = [
        f"{robots_n} robots x {seconds:g} s of 500 Hz telemetry in batches of {BATCH} samples,"
        " decoded from msgpack frames and stored by the link's Ingestor (group commit, acks"
        " after the commit); SQLite WAL, synchronous=NORMAL; the WebSocket transport is not"
        " included",
        f"fetch: {fetch['fetch_samples']:.0f} samples ({fetch_minutes:g} min at 500 Hz), 4 plot"
        " channels, 2000 points each (per-bucket min/max summaries stored at ingest, then LTTB;"
        " windows of up to 64 x max_points samples decode the full-rate data), median of the"
        " warm runs",
        f"small batches: {small_robots} robots x {small_seconds:g} s in batches of"
        f" {SMALL_BATCH} samples, lockstep rounds (each robot's next {per_tx} batches after all"
        f" acks of the round): {per_tx} batches per store_group transaction, as the link's"
        " ingest_gather_s groups a controller sending every 0.1 s (ungrouped: 1 per"
        " transaction, as before that window); small_cpu_s_per_1e6 is this process's CPU time"
        " per million samples",
        "goals: samples_per_s >= 50,000, bytes_per_sample <= 24, lost = 0, fetch_30min_ms < 300",
        "no peer: no other open project ingests this robot's telemetry format",
    ]
    if quick:
        notes.append("quick mode: fetch_30min_ms is measured on a 2 min session")
    _ = stored_new
    return {"name": NAME, "metrics": metrics, "peers": {}, "notes": notes}


def main(argv: list[str] | None = None) -> None:
    import argparse
    import json

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true", help="only the small-batch phase")
    ap.add_argument("--robots", type=int, default=20)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    res = (
        run_small(args.robots, args.seconds, batches_per_transaction())
        if args.small
        else run(args.quick)
    )
    print(json.dumps(res))


if __name__ == "__main__":
    main()
