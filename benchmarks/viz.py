"""Viz: live pose updates delivered to viewers of the 3D view through the console's proxy, with
1 and 4 robots and 3 viewers each; delay from bus publish to the viewer's socket; server CPU.

Setup: the console server (``create_app``, SQLite, one uvicorn worker) runs in a subprocess;
in it a publisher puts live telemetry on the app's :class:`backend.live.bus.LiveBus` exactly as
the robot link does with its defaults (50 Hz decimated samples, one bus message per 0.1 s
controller batch, so 5 samples per message). The viewers are Python WebSocket clients in the
parent process speaking viser's protocol (subprotocol ``viser-v1.1.1``, a first
``ViewerCameraMessage``, zstd + msgpack frames) THROUGH the console's authenticated proxy
(``/api/v1/robots/{id}/viewer``, session cookie), like a browser would.

Metrics (``rate_hz``, ``median_delay_ms`` ... for the 4-robot case, ``*_1robot`` for 1 robot):
- ``rate_hz``: shoulder pose messages received per second per viewer, (n - 1) / (last - first
  receipt) (mean over viewers; ``min_rate_hz`` the slowest viewer); the telemetry carries 50
  samples/s and the view's pose frames are capped at ``PNEUMARM_VIZ_POSE_HZ`` (50);
  ``samples_shown``: the fraction of published samples that reached every viewer
  as their own pose (the rest were coalesced);
- ``median_delay_ms`` / ``p95_delay_ms``: per pose, from the publisher's ``bus.publish`` call
  to viser putting the frame on the socket (its frame ``timestampSec``; same process, same
  clock) -- the k-th sample of a burst is paced ``k/50`` s after the burst arrives, so this
  includes the pacing (:mod:`backend.viz.feed`); ``median_first_delay_ms`` is the first sample
  of each burst only (processing alone); ``median_recv_delay_ms`` is to receipt by the viewer
  process (CLOCK_MONOTONIC, shared by both processes on Linux), through the proxy;
- ``cpu_pct``: CPU time of the server process (all threads) / wall time during the window, % of
  one core; ``cpu_pct_unviewed`` the same load published for robots nobody views (bus + link
  publisher only), so the view's own cost is the difference;
- ``main_loop_cpu_pct``: CPU of the thread running the server's event loop (the one serving the
  robot links and the viewer proxy), ``viz_loop_cpu_pct`` of the 3D view's own loop thread
  (feeds, scene updates); the rest of ``cpu_pct`` is viser's threads and worker threads;
- ``main_loop_lag_p99_ms`` / ``main_loop_lag_max_ms``: how late the server's event loop ran a
  10 ms timer during the window (what a robot link's heartbeat would feel);
  ``join_lag_max_ms`` the same while the case's viewers connected (each robot's view server
  and scene starting, the replays of the scene sent through the proxy);
- ``kb_s_per_viewer``: bytes received per viewer per second.

No peer: no other open project serves a live 3D view of this robot (peers: none).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

NAME = "viz"
PREFIX = "@@BENCH "
RATE = 50.0  # live samples per second on the bus (PNEUMARM_LINK_LIVE_RATE_HZ)
PER_BURST = 5  # samples per bus message (0.1 s controller batches)
LAGS: list[float] = []  # the server loop's timer lateness since the last command (s)
VIEWERS = 3
EMAIL, PASSWORD = "viz.bench@bench.example", "viz-bench-password-123"


def pose_q(k: int) -> tuple[float, float]:
    """Sample k's joint angles: the shoulder on a 1 mrad grid, so a pose names its sample."""
    return (-1.2 + 0.001 * (k % 1500), 0.3 + 0.0005 * (k % 1500))


def sample_of(angle: float) -> int:
    return round((angle + 1.2) / 0.001) % 1500


# --- the server process -------------------------------------------------------------------------


def _emit(obj: dict[str, Any]) -> None:
    sys.stdout.write(PREFIX + json.dumps(obj) + "\n")
    sys.stdout.flush()


def _seed(url: str, robots: int) -> list[str]:
    from backend.core.db import Database
    from backend.core.migrate import upgrade
    from backend.core.security import make_password_hasher
    from backend.core.settings import Settings
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot
    from backend.users.schemas import UserCreate
    from backend.users.service import create_user, get_or_create_clinic

    upgrade(url)
    database = Database(url)
    hasher = make_password_hasher(Settings(mode="dev", argon2_time_cost=1, argon2_memory_kib=64))
    ids = []
    with database.writer() as db:
        clinic = get_or_create_clinic(db, "Viz Bench Clinic")
        create_user(
            db, hasher, clinic.id,
            UserCreate(email=EMAIL, full_name="Viz Bench", role="therapist", password=PASSWORD),
        )  # fmt: skip
        for k in range(robots):
            r, _ = create_robot(db, clinic.id, RobotCreate(serial=f"VIZ-BENCH-{k}"))
            ids.append(str(r.id))
        db.commit()
    database.dispose()
    return ids


def _thread_cpu_s(native_id: int) -> float:
    """CPU time (user + system, s) of one thread of this process (Linux /proc)."""
    try:
        fields = Path(f"/proc/self/task/{native_id}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return float("nan")
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


async def _lag_probe(lags: list[float], stop: asyncio.Event, period: float = 0.01) -> None:
    """How late the server's event loop (the one serving the robot links) runs a 10 ms timer."""
    loop = asyncio.get_running_loop()
    while not stop.is_set():
        t0 = loop.time()
        await asyncio.sleep(period)
        lags.append(max(0.0, loop.time() - t0 - period))


async def _publish(app: Any, robot_ids: list[str], seconds: float) -> dict[str, Any]:
    joining = list(LAGS)  # since the last command: the viewers connecting, servers starting
    LAGS.clear()
    out = await _publish_window(app, robot_ids, seconds)
    out["join_lags"] = joining
    return out


async def _publish_window(app: Any, robot_ids: list[str], seconds: float) -> dict[str, Any]:
    """Publish the link's pattern for ``robot_ids`` for ``seconds``; publish times per sample
    (perf_counter) and the process's CPU over the window."""
    import uuid

    from backend.link.hub import get_link
    from backend.viz.server import get_viz
    from backend.viz.wire import live_telemetry

    bus = get_link(app).bus
    hub = get_viz(app)

    def counters() -> dict[str, tuple[int, int]]:
        out = {}
        for rid in robot_ids:
            rv = hub.get(rid)
            out[rid] = (rv.feed.poses_applied, rv.feed.superseded) if rv else (0, 0)
        return out

    before = counters()
    sessions = {rid: str(uuid.uuid4()) for rid in robot_ids}
    period = PER_BURST / RATE
    bursts = round(seconds / period)
    published: dict[str, dict[int, float]] = {rid: {} for rid in robot_ids}
    main_tid = threading.get_native_id()
    viz_thread = getattr(hub, "_thread", None)
    viz_tid = getattr(viz_thread, "native_id", None)
    lags: list[float] = []
    stop = asyncio.Event()
    probe = asyncio.create_task(_lag_probe(lags, stop))
    cpu0, wall0 = time.process_time(), time.perf_counter()
    main0 = _thread_cpu_s(main_tid)
    viz0 = _thread_cpu_s(viz_tid) if viz_tid else float("nan")
    t_next = wall0
    for b in range(bursts):
        delay = t_next - time.perf_counter()
        if delay > 0:
            await asyncio.sleep(delay)
        ks = [b * PER_BURST + i for i in range(PER_BURST)]
        for rid in robot_ids:
            msg = live_telemetry(rid, sessions[rid], ks, [k / RATE for k in ks],
                                 [pose_q(k) for k in ks])  # fmt: skip
            now = time.perf_counter()
            for k in ks:
                published[rid][k] = now
            await bus.publish(rid, msg)
        t_next += period
    await asyncio.sleep(0.3)  # let the last burst pace out
    cpu1, wall1 = time.process_time(), time.perf_counter()
    main1 = _thread_cpu_s(main_tid)
    viz1 = _thread_cpu_s(viz_tid) if viz_tid else float("nan")
    stop.set()
    await probe
    after = counters()
    return {
        "applied": {r: after[r][0] - before[r][0] for r in robot_ids},
        "superseded": {r: after[r][1] - before[r][1] for r in robot_ids},
        "published": {rid: {str(k): v for k, v in p.items()} for rid, p in published.items()},
        "cpu_s": cpu1 - cpu0,
        "main_cpu_s": main1 - main0,
        "viz_cpu_s": viz1 - viz0,
        "lags": lags,
        "wall_s": wall1 - wall0,
        "samples": bursts * PER_BURST,
    }


def _start_sampler(native_id: int, ident: int) -> None:
    """Sample the event loop thread's Python stack every 2 ms; on exit, print the most common
    innermost frames outside the idle ``select`` to stderr (PNEUMARM_VIZ_BENCH_SAMPLE=1)."""
    import atexit
    import collections
    import traceback

    counts: collections.Counter[str] = collections.Counter()
    total = [0]

    def run() -> None:
        while True:
            time.sleep(0.002)
            frame = sys._current_frames().get(ident)
            if frame is None:
                continue
            stack = traceback.extract_stack(frame)
            total[0] += 1
            if stack and stack[-1].name == "select":
                continue
            key = " < ".join(f"{Path(f.filename).name}:{f.lineno}:{f.name}" for f in stack[-4:])
            counts[key] += 1

    def report() -> None:
        sys.stderr.write(f"sampler: {total[0]} samples of the loop thread\n")
        for key, n in counts.most_common(25):
            sys.stderr.write(f"{n:6d} {key}\n")

    atexit.register(report)
    threading.Thread(target=run, daemon=True, name="bench-sampler").start()


async def _serve(db_url: str, robots: int) -> None:
    import uvicorn

    from backend.core.settings import Settings
    from backend.main import create_app

    ids = _seed(db_url, robots)
    settings = Settings(
        mode="dev", database_url=db_url, auto_migrate=False, argon2_time_cost=1,
        argon2_memory_kib=64, login_ip_per_minute=10_000, log_level="WARNING",
        data_dir=Path(db_url.removeprefix("sqlite:///")).parent,
    )  # fmt: skip
    app = create_app(settings)
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning", lifespan="on")
    )
    serving = asyncio.create_task(server.serve())
    while not server.started:
        await asyncio.sleep(0.02)
    port = server.servers[0].sockets[0].getsockname()[1]
    # the telemetry domain compiles its numba kernels in a thread at start-up (LLVM holds the
    # GIL for long stretches): wait for it, so that the cases measure the view, not that
    warm = [t for t in threading.enumerate() if t.name == "telemetry-warm-up"]
    t_warm = time.perf_counter()
    for t in warm:
        await asyncio.to_thread(t.join, 300)
    warm_s = time.perf_counter() - t_warm
    if os.environ.get("PNEUMARM_VIZ_BENCH_SAMPLE"):  # diagnosis: where the loop thread is
        _start_sampler(threading.get_native_id(), threading.get_ident())
    never = asyncio.Event()
    lag_task = asyncio.create_task(_lag_probe(LAGS, never))
    _emit({"port": port, "robots": ids, "telemetry_warm_up_wait_s": warm_s})
    loop = asyncio.get_running_loop()
    while True:
        line = (await loop.run_in_executor(None, sys.stdin.readline)).strip()
        if not line or line == "quit":
            break
        cmd = json.loads(line)
        _emit(await _publish(app, cmd["robots"], float(cmd["seconds"])))
    lag_task.cancel()
    server.should_exit = True
    await serving


# --- the viewers (parent process) ---------------------------------------------------------------


class _Viewer:
    def __init__(self, url: str, cookie: str) -> None:
        from backend.viz.wire import ViewerClient

        self.client = ViewerClient(url, cookie)
        self.poses: list[tuple[int, float, float]] = []  # (sample, sent, received)
        self.bytes = 0
        self.recording = False

    async def run(self, ready: asyncio.Event) -> None:
        from backend.viz.style import NODES
        from backend.viz.wire import z_angle

        shoulder = NODES["shoulder"]
        async with self.client as c:
            await c.replay()
            ready.set()
            while True:
                f = await c.frame(timeout=60)
                if not self.recording:
                    continue
                self.bytes += f.size
                for m in f.messages:
                    if m["type"] == "SetOrientationMessage" and m["name"] == shoulder:
                        self.poses.append((sample_of(z_angle(m["wxyz"])), f.sent, f.received))


def _pct(a: list[float], q: float) -> float:
    s = sorted(a)
    return s[min(len(s) - 1, max(0, round(q / 100 * (len(s) - 1))))] if s else float("nan")


def _case(
    proc: subprocess.Popen[str], port: int, cookie: str, robots: list[str], seconds: float
) -> dict[str, Any]:
    async def go() -> tuple[list[tuple[str, _Viewer]], dict[str, Any]]:
        viewers = [
            (rid, _Viewer(f"ws://127.0.0.1:{port}/api/v1/robots/{rid}/viewer", cookie))
            for rid in robots
            for _ in range(VIEWERS)
        ]
        events = [asyncio.Event() for _ in viewers]
        tasks = [asyncio.create_task(v.run(e)) for (_, v), e in zip(viewers, events, strict=True)]
        await asyncio.wait_for(asyncio.gather(*(e.wait() for e in events)), 60)
        await asyncio.sleep(0.5)
        for _, v in viewers:
            v.recording = True
        loop = asyncio.get_running_loop()
        out = await loop.run_in_executor(None, _command, proc, robots, seconds)
        await asyncio.sleep(0.3)
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(BaseException):
                await t
        return viewers, out

    viewers, out = asyncio.run(go())
    window = out["wall_s"]
    rates, shown, delays, firsts, recv = [], [], [], [], []
    kb = []
    for rid, v in viewers:
        pub = {int(k): t for k, t in out["published"][rid].items()}
        seen = [(k, s, r) for k, s, r in v.poses if k in pub]
        got = sorted(r for _, _, r in seen)
        rates.append((len(got) - 1) / (got[-1] - got[0]) if len(got) > 1 else 0.0)
        shown.append(len({k for k, _, _ in seen}) / len(pub))
        kb.append(v.bytes / window / 1e3)
        for k, sent, received in seen:
            delays.append((sent - pub[k]) * 1e3)
            recv.append((received - pub[k]) * 1e3)
            if k % PER_BURST == 0:
                firsts.append((sent - pub[k]) * 1e3)
    return {
        "rate_hz": statistics.fmean(rates),
        "min_rate_hz": min(rates),
        "samples_shown": statistics.fmean(shown),
        "median_delay_ms": statistics.median(delays),
        "p95_delay_ms": _pct(delays, 95),
        "median_first_delay_ms": statistics.median(firsts),
        "median_recv_delay_ms": statistics.median(recv),
        "cpu_pct": 100.0 * out["cpu_s"] / window,
        "main_loop_cpu_pct": 100.0 * out["main_cpu_s"] / window,
        "main_loop_lag_p99_ms": _pct(out["lags"], 99) * 1e3,
        "main_loop_lag_max_ms": max(out["lags"], default=float("nan")) * 1e3,
        "join_lag_max_ms": max(out["join_lags"], default=float("nan")) * 1e3,
        "viz_loop_cpu_pct": 100.0 * out["viz_cpu_s"] / window,
        "kb_s_per_viewer": statistics.fmean(kb),
        "samples_per_robot": out["samples"],
        "applied_fraction": statistics.fmean(out["applied"][r] / out["samples"] for r in robots),
        "superseded_per_robot": statistics.fmean(out["superseded"][r] for r in robots),
    }


def _read(proc: subprocess.Popen[str]) -> dict[str, Any]:
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith(PREFIX):
            out: dict[str, Any] = json.loads(line[len(PREFIX) :])
            return out
    raise RuntimeError("the viz bench server ended early")


def _command(proc: subprocess.Popen[str], robots: list[str], seconds: float) -> dict[str, Any]:
    assert proc.stdin is not None
    proc.stdin.write(json.dumps({"robots": robots, "seconds": seconds}) + "\n")
    proc.stdin.flush()
    return _read(proc)


def _once(seconds: float) -> dict[str, Any]:
    """One run: a fresh server process, the 1-robot and 4-robot cases and the unviewed one."""
    import httpx

    from backend.core.security import SESSION_COOKIE

    with tempfile.TemporaryDirectory(prefix="viz-bench-") as tmp:
        url = f"sqlite:///{Path(tmp) / 'viz.db'}"
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen(
            [sys.executable, "-m", "benchmarks.viz", "serve", url, "9"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
            text=True, env=env, cwd=Path(__file__).resolve().parents[1],
            stderr=None if env.get("PNEUMARM_VIZ_BENCH_SAMPLE") else subprocess.DEVNULL,
        )  # fmt: skip
        try:
            hello = _read(proc)
            port, ids = int(hello["port"]), list(hello["robots"])
            warm_s = float(hello.get("telemetry_warm_up_wait_s") or 0.0)
            r = httpx.post(
                f"http://127.0.0.1:{port}/api/v1/auth/login",
                json={"email": EMAIL, "password": PASSWORD},
                timeout=30,
            )
            r.raise_for_status()
            cookie = f"{SESSION_COOKIE}={r.cookies[SESSION_COOKIE]}"
            one = _case(proc, port, cookie, ids[:1], seconds)
            four = _case(proc, port, cookie, ids[1:5], seconds)
            unviewed = _command(proc, ids[5:9], seconds)
        finally:
            if proc.stdin is not None:
                with contextlib.suppress(Exception):
                    proc.stdin.write("quit\n")
                    proc.stdin.flush()
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
    metrics: dict[str, Any] = dict(four)
    metrics["cpu_pct_unviewed"] = 100.0 * unviewed["cpu_s"] / unviewed["wall_s"]
    metrics["telemetry_warm_up_wait_s"] = warm_s
    for k, v in one.items():
        metrics[f"{k}_1robot"] = v
    return metrics


def run(quick: bool = False) -> dict[str, Any]:
    """``runs`` (3; 1 in quick mode) independent runs; every metric is the median over runs."""
    seconds = 2.0 if quick else 10.0
    runs = 1 if quick else 3
    load0 = os.getloadavg()[0]
    results = [_once(seconds) for _ in range(runs)]
    load1 = os.getloadavg()[0]
    metrics: dict[str, Any] = {}
    for k in results[0]:
        vals = [r[k] for r in results]
        v = statistics.median(vals)
        metrics[k] = round(v, 3) if isinstance(v, float) else v
    metrics["robots"], metrics["viewers_per_robot"], metrics["window_s"] = 4, VIEWERS, seconds
    metrics["runs"] = runs
    per_run = ", ".join(
        f"{r['rate_hz']:.1f} Hz / {r['median_delay_ms']:.1f} ms" for r in results
    )
    notes = [
        "peers: none (no other open project serves a live 3D view of this robot)",
        f"medians of {runs} runs (a fresh server process each); 4-robot rate_hz / median_delay_ms"
        f" per run: {per_run}",
        f"telemetry: {RATE:g} samples/s per robot in bursts of {PER_BURST} (the link's defaults:"
        " PNEUMARM_LINK_LIVE_RATE_HZ=50, 0.1 s controller batches); the view paces each burst"
        " out at the samples' spacing (pose frames capped at PNEUMARM_VIZ_POSE_HZ=50), so"
        " median_delay_ms includes up to 80 ms of pacing and median_first_delay_ms is the"
        " processing delay alone",
        "the telemetry domain's numba warm-up now finishes before the app serves; the bench"
        " still waits for a warm-up thread if an older server runs one"
        " (telemetry_warm_up_wait_s)",
        "viewers are Python clients through the console's proxy (not browsers): server-to-wire"
        " figures, not browser frame rates",
        "cpu_pct: the console server process (uvicorn, bus, publisher, 1 viser server per robot);"
        " cpu_pct_unviewed: the same publishing for 4 robots nobody views; main_loop_cpu_pct:"
        " its event-loop thread only (robot links, proxy), viz_loop_cpu_pct: the view's own loop"
        " thread; the rest is viser's threads",
        f"2 shared cores; other engineers' jobs ran at the same time (noisy): load average"
        f" (1 min) {load0:.1f} at the start, {load1:.1f} at the end",
    ]
    return {"name": NAME, "metrics": metrics, "peers": {}, "notes": notes}


if __name__ == "__main__" and len(sys.argv) >= 4 and sys.argv[1] == "serve":
    asyncio.run(_serve(sys.argv[2], int(sys.argv[3])))
