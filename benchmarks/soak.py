"""Soak (issue 9) / load (issue 5): N real controllers at 500 Hz, console users and live viewers.

The whole system as OS processes on this machine: ``pneumarm serve`` (uvicorn, one worker,
SQLite in a fresh data dir; ``--database-url`` for PostgreSQL), N ``pneumarm controller --sim``
processes (the twin at 500 Hz, each with its own spool), and in this process (asyncio): one
driver per robot running sessions back to back through the API (create, arm when the robot
holds, start, wait for the end; a protective stop is ended with ``stop`` and counted by cause),
M console users (logged in, one cookie each) polling the patient list, a session's detail, a
telemetry window (``max_points=500``) of a running session and the dashboard lists with 0.5 to
1.5 s think time, and V viewers holding ``WS /api/v1/live/robots/{id}``.

At the end the controllers are stopped (SIGTERM: valves closed, spool delivered; what is left
in a spool is replayed by a restart) and EVERY session's stored telemetry is counted by
sequence (chunks must cover 0 .. N-1 exactly once) against what its controller says it
recorded. RSS of the server and of the controllers is sampled every 10 s (/proc).

Metrics: ``lost_samples`` (recorded minus stored, plus gaps), ``samples_total``,
``api_p50_ms`` / ``api_p99_ms`` (console users, every endpoint) and per endpoint,
``sessions_completed`` / ``sessions_stopped_protective`` with the stop causes, the achieved
loop rate (samples / telemetry time span; the loop skips missed deadlines, so fewer samples
than 500/s means missed ticks), live messages per viewer, RSS first / last / slope.

``python -m benchmarks.soak --robots 20 --minutes 10 --users 50 --viewers 20`` is the full run
(``make verify``); ``pneumarm bench soak --json --quick`` the 25 s one a test runs;
``pneumarm bench load20`` is issue 5's load (20 robots, 2 min, 20 viewers, no users).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import random
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import tempfile
import time
import uuid
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import finish_cli
from benchmarks.link_fixtures import EXERCISE, PATIENT

ROOT = Path(__file__).resolve().parents[1]
PNEUMARM = [sys.executable, "-m", "pneumarm.cli"]
PASSWORD = "soak-password-long-enough"
CLINIC = "Soak Clinic"
THERAPIST = "therapist@soak-clinic.example"
RATE_HZ = 500.0
SCOPES = ["read:patients", "write:patients", "read:exercises", "write:exercises",
          "read:sessions", "write:sessions", "read:robots"]  # fmt: skip
ROBOT_KINDS = ("twin", "protocol")
RECORDED = re.compile(r"telemetry of session ([0-9a-f-]{36}): (\d+) samples recorded")
TERMINAL = ("completed", "stopped", "aborted")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loadavg() -> str:
    """``uptime``'s load averages (1, 5, 15 min)."""
    try:
        return " ".join(Path("/proc/loadavg").read_text().split()[:3])
    except OSError:
        return "?"


def rss_mb(pid: int) -> float | None:
    """Resident set size of ``pid`` in MB (psutil when installed, else /proc)."""
    try:
        import psutil  # type: ignore[import-untyped]

        return float(psutil.Process(pid).memory_info().rss) / 1e6
    except ImportError:
        pass
    except Exception:
        return None
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024 / 1e6
    except OSError:
        return None
    return None


def slope_per_min(series: list[tuple[float, float]]) -> float:
    """Least-squares slope of (t s, MB) in MB/min (0 for fewer than 3 points)."""
    if len(series) < 3:
        return 0.0
    t = np.asarray([p[0] for p in series]) / 60.0
    y = np.asarray([p[1] for p in series])
    return float(np.polyfit(t, y, 1)[0])


def pct(values: list[float], q: float) -> float:
    return round(float(np.percentile(np.asarray(values), q)), 2) if values else 0.0


@dataclass
class Robot:
    index: int
    id: str
    serial: str
    token: str
    spool: Path
    patient_id: str = ""
    proc: subprocess.Popen[bytes] | None = None
    port: int = 0  # what its controller connects to (the server, or a proxy in front of it)
    sessions: list[str] = field(default_factory=list)


class System:
    """Server + controllers as OS processes on a temp data dir (see the module doc)."""

    def __init__(
        self,
        tmp: Path,
        n_robots: int,
        *,
        database_url: str | None = None,
        redis_url: str | None = None,
        rate_hz: float = RATE_HZ,
        robot_kind: str = "twin",
    ) -> None:
        if robot_kind not in ROBOT_KINDS:
            raise ValueError(f"robot_kind must be one of {ROBOT_KINDS}, got {robot_kind!r}")
        self.robot_kind = robot_kind
        self.tmp = tmp
        self.data = tmp / "data"
        self.data.mkdir(parents=True, exist_ok=True)
        self.database_url = database_url or f"sqlite:///{self.data / 'pneumarm.db'}"
        self.redis_url = redis_url
        self.rate_hz = rate_hz
        self.port = free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        self.server: subprocess.Popen[bytes] | None = None
        self.server_starts = 0
        self.robots: list[Robot] = []
        self.api_key = ""
        self.exercise_id = ""
        self._engine: Any = None
        self._seed(n_robots)

    # ------------------------------------------------------------------ set-up

    def _seed(self, n: int) -> None:
        from backend import demo
        from backend.api_keys.service import create_api_key
        from backend.core.db import Database
        from backend.core.migrate import upgrade
        from backend.core.security import make_password_hasher
        from backend.core.settings import Settings
        from backend.robots.schemas import RobotCreate
        from backend.robots.service import create_robot

        upgrade(self.database_url)
        database = Database(self.database_url)
        hasher = make_password_hasher(Settings(mode="dev", data_dir=self.data))
        with database.writer() as db:
            res = demo.seed(db, CLINIC, password=PASSWORD, hasher=hasher)
            cid = uuid.UUID(res["clinic_id"])
            for k in range(n):
                serial = f"R-SOAK-{k + 1:02d}"
                robot, token = create_robot(db, cid, RobotCreate(serial=serial))
                spool = self.tmp / f"robot-{k + 1:02d}.spool.db"
                self.robots.append(Robot(k, str(robot.id), serial, token, spool))
            _row, self.api_key = create_api_key(db, cid, "soak harness", SCOPES)
            db.commit()
        database.dispose()

    def env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("PNEUMARM_")}
        env.update(
            PNEUMARM_MODE="dev",
            PNEUMARM_DATA_DIR=str(self.data),
            PNEUMARM_DATABASE_URL=self.database_url,
            # 50 users + viewers log in from 127.0.0.1 within a minute (default 30/min/IP)
            PNEUMARM_LOGIN_IP_PER_MINUTE="100000",
        )
        if self.redis_url:
            env["PNEUMARM_REDIS_URL"] = self.redis_url
        return env

    def start_server(self, wait: float = 90.0) -> None:
        import httpx

        log = open(self.tmp / "server.log", "ab")  # noqa: SIM115 - lives with the process
        self.server = subprocess.Popen(
            [*PNEUMARM, "serve", "--host", "127.0.0.1", "--port", str(self.port),
             "--log-level", "warning"],
            cwd=ROOT, env=self.env(), stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip
        self.server_starts += 1
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            if self.server.poll() is not None:
                raise RuntimeError(f"server exited: {self.tail('server.log')}")
            with contextlib.suppress(httpx.HTTPError):
                if httpx.get(self.base + "/readyz", timeout=2).status_code == 200:
                    return
            time.sleep(0.2)
        raise RuntimeError(f"server not ready after {wait} s")

    def kill_server(self) -> None:
        if self.server is not None and self.server.poll() is None:
            self.server.send_signal(signal.SIGKILL)
            self.server.wait(10)

    def start_controller(self, r: Robot) -> None:
        port = r.port or self.port
        log = open(self.tmp / f"controller-{r.index + 1:02d}.log", "ab")  # noqa: SIM115
        r.proc = subprocess.Popen(
            [*PNEUMARM, "controller", "--server", f"ws://127.0.0.1:{port}", "--robot-id",
             r.serial, "--sim", "--spool", str(r.spool), "--backoff-max", "1.0",
             "--rate", f"{self.rate_hz:g}", "--seed", str(r.index + 1)],
            cwd=ROOT, env={**self.env(), "PNEUMARM_ROBOT_TOKEN": r.token},
            stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip

    def kill_controller(self, r: Robot) -> None:
        if r.proc is not None and r.proc.poll() is None:
            r.proc.send_signal(signal.SIGKILL)
            r.proc.wait(10)

    def stop_controller(self, r: Robot, timeout: float = 60.0) -> None:
        if r.proc is not None and r.proc.poll() is None:
            r.proc.terminate()
            try:
                r.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                r.proc.kill()
                r.proc.wait(10)

    def close(self) -> None:
        for r in self.robots:
            if r.proc is not None and r.proc.poll() is None:
                r.proc.kill()
                r.proc.wait(10)
        if self.server is not None and self.server.poll() is None:
            self.server.terminate()
            try:
                self.server.wait(15)
            except subprocess.TimeoutExpired:
                self.server.kill()
                self.server.wait(10)
        if self._engine is not None:
            self._engine.dispose()

    def tail(self, log: str, n: int = 2000) -> str:
        try:
            return (self.tmp / log).read_text(errors="replace")[-n:]
        except OSError:
            return ""

    # ------------------------------------------------------------------ the API (sync)

    def client(self) -> Any:
        import httpx

        return httpx.Client(
            base_url=self.base, headers={"Authorization": f"Bearer {self.api_key}"}, timeout=60
        )

    def wait_online(self, robots: list[Robot], wait: float = 300.0) -> None:
        with self.client() as c:

            def offline() -> list[Robot]:
                links = {r.id: c.get(f"/api/v1/robots/{r.id}/link").json() for r in robots}
                return [r for r in robots if not links[r.id].get("online")]

            try:
                wait_until(lambda: not offline(), wait, f"{len(robots)} controllers online")
            except RuntimeError:
                late = offline()
                for r in late[:2]:
                    say(f"{r.serial} offline; alive={r.proc is not None and r.proc.poll() is None}:"
                        f" {self.tail(f'controller-{r.index + 1:02d}.log', 1500)}")  # fmt: skip
                say(f"server log: {self.tail('server.log', 1500)}")
                raise

    def start_protocol_robots(self) -> None:
        """Every robot as a :mod:`benchmarks.protocol_robots` robot, all in ONE process."""
        spec = self.tmp / "protocol-robots.json"
        spec.write_text(json.dumps(
            [{"index": r.index, "serial": r.serial, "token": r.token} for r in self.robots]
        ))  # fmt: skip
        log = open(self.tmp / "protocol-robots.log", "ab")  # noqa: SIM115
        proc = subprocess.Popen(
            [sys.executable, "-m", "benchmarks.protocol_robots", "--server",
             f"ws://127.0.0.1:{self.port}", "--robots", str(spec), "--log-dir", str(self.tmp)],
            cwd=ROOT, env=self.env(), stdout=log, stderr=subprocess.STDOUT,
        )  # fmt: skip
        for r in self.robots:
            r.proc = proc

    def boot_controllers(self, wave: int = 5) -> None:
        """Start the controllers a few at a time (20 Python start-ups at once on 2 cores take
        minutes), each wave online before the next; protocol robots start in one process."""
        if self.robot_kind == "protocol":
            self.start_protocol_robots()
            self.wait_online(self.robots)
            return
        for k in range(0, len(self.robots), wave):
            group = self.robots[k : k + wave]
            for r in group:
                self.start_controller(r)
            self.wait_online(group)

    def make_fixtures(self, reps: int) -> None:
        """One patient per robot and one circle exercise of ``reps`` repetitions."""
        with self.client() as c:
            ex = {**EXERCISE, "name": f"Soak circle x{reps}"}
            timing = {**EXERCISE["spec"]["timing"], "repetitions": reps, "rest": 0.5}
            ex["spec"] = {**EXERCISE["spec"], "timing": timing}
            r = c.post("/api/v1/exercises", json=ex)
            r.raise_for_status()
            self.exercise_id = r.json()["id"]
            for rb in self.robots:
                body = {**PATIENT, "identifier": f"SOAK-{rb.index + 1:02d}"}
                r = c.post("/api/v1/patients", json=body)
                r.raise_for_status()
                rb.patient_id = r.json()["id"]

    # ------------------------------------------------------------------ the stores

    def chunks(self, session_id: str) -> list[tuple[int, int, int, float, float]]:
        """(seq_start, seq_end, n, t_start, t_end) of a session's stored telemetry."""
        from sqlalchemy import create_engine, select

        from backend.models.clinical import TelemetryChunk as C

        if self._engine is None:
            self._engine = create_engine(self.database_url)
        q = (
            select(C.seq_start, C.seq_end, C.n, C.t_start, C.t_end)
            .where(C.session_id == uuid.UUID(session_id))
            .order_by(C.seq_start)
        )
        with self._engine.connect() as con:
            rows = con.execute(q).all()
        return [(int(a), int(b), int(n), float(t0), float(t1)) for a, b, n, t0, t1 in rows]

    @staticmethod
    def coverage(chunks: list[tuple[int, int, int, float, float]]) -> tuple[int, int]:
        """(samples stored, gaps + overlaps): chunks must tile 0 .. N-1."""
        bad, expect, total = 0, 0, 0
        for a, b, n, _t0, _t1 in chunks:
            if a != expect or n != b - a + 1:
                bad += 1
            expect = max(expect, b + 1)
            total += n
        return total, bad

    @staticmethod
    def spooled(spool: Path) -> dict[str, tuple[int, int]]:
        """Unacknowledged samples per session in a spool: {session: (count, max seq)}."""
        if not spool.exists():
            return {}
        con = sqlite3.connect(f"file:{spool}?mode=ro", uri=True, timeout=10)
        try:
            rows = con.execute(
                "SELECT session_id, SUM(n), MAX(seq_start + n - 1) FROM batch GROUP BY session_id"
            ).fetchall()
        except sqlite3.OperationalError:  # not created yet
            return {}
        finally:
            con.close()
        return {str(sid): (int(n), int(m)) for sid, n, m in rows if n}

    def recorded(self) -> dict[str, int]:
        """What the controllers logged at their graceful exits: {session: samples recorded}."""
        out: dict[str, int] = {}
        for log in sorted(self.tmp.glob("controller-*.log")):
            for sid, n in RECORDED.findall(log.read_text(errors="replace")):
                out[sid] = max(out.get(sid, 0), int(n))
        return out

    def drain_spools(self, robots: list[Robot], wait: float = 120.0) -> int:
        """Restart the controllers whose spool still holds samples until it is empty; returns
        how many were restarted (each is stopped again)."""
        left = [r for r in robots if self.spooled(r.spool)]
        for r in left:
            self.start_controller(r)
        for r in left:
            wait_until(lambda r=r: not self.spooled(r.spool), wait, f"spool of {r.serial} replayed")  # type: ignore[misc]
            self.stop_controller(r)
        return len(left)


def say(msg: str) -> None:
    """Progress on stderr (stdout carries the JSON)."""
    print(f"{time.strftime('%H:%M:%S')} {msg}", file=sys.stderr, flush=True)


def wait_until(pred: Callable[[], Any], timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while True:
        try:
            v = pred()
        except Exception:
            v = None
        if v:
            return v
        if time.monotonic() > deadline:
            raise RuntimeError(f"not within {timeout} s: {what}")
        time.sleep(0.2)


# ---------------------------------------------------------------------- load (asyncio)


class Load:
    """Drivers, console users and viewers against a running :class:`System`."""

    def __init__(self, system: System, users: int, viewers: int, think: tuple[float, float]):
        self.sys = system
        self.n_users = users
        self.n_viewers = viewers
        self.think = think
        self.lat: dict[str, list[float]] = defaultdict(list)
        self.driver_lat: dict[str, list[float]] = defaultdict(list)
        self.errors: dict[str, int] = defaultdict(int)
        self.error_samples: list[str] = []
        self.live: list[dict[str, int]] = []
        self.stop_causes: dict[str, int] = defaultdict(int)
        self.outcomes: dict[str, int] = defaultdict(int)
        self.start_refused = 0
        self.stop_flag = asyncio.Event()
        self.rss: dict[str, list[tuple[float, float]]] = {"server": [], "controllers": []}
        self.lat_at: list[tuple[float, float]] = []  # (s since t0, ms) of every console request
        self.t0 = time.monotonic()
        self.paused = asyncio.Event()  # cleared: every driver and user waits
        self.paused.set()
        self.hold: set[int] = set()  # robots whose driver starts no new session (chaos)

    async def login(self, client: Any) -> str:
        for _ in range(60):  # 503 "database busy" under the robots' ingest: retried
            r = await self.timed(client, self.driver_lat, "login", "POST", "/api/v1/auth/login",
                                 json={"email": THERAPIST, "password": PASSWORD})  # fmt: skip
            if r is not None and r.status_code == 200:
                return "; ".join(f"{k}={v}" for k, v in client.cookies.items())
            await asyncio.sleep(1.0 + random.random())
        raise RuntimeError("login failed 60 times")

    async def timed(self, client: Any, table: dict[str, list[float]], key: str,
                    method: str, url: str, **kw: Any) -> Any:  # fmt: skip
        t0 = time.perf_counter()
        try:
            r = await client.request(method, url, **kw)
        except Exception as exc:
            self.errors[f"{key}: {type(exc).__name__}"] += 1
            return None
        ms = (time.perf_counter() - t0) * 1e3
        table[key].append(ms)
        if table is self.lat:
            self.lat_at.append((time.monotonic() - self.t0, ms))
        if r.status_code >= 400:
            self.errors[f"{key}: {r.status_code}"] += 1
            if len(self.error_samples) < 8:
                self.error_samples.append(f"{key} {r.status_code}: {r.text[:200]}")
        return r

    # -------------------------------------------------------------- robots

    def running_sessions(self) -> list[str]:
        return [r.sessions[-1] for r in self.sys.robots if r.sessions]

    async def drive(self, r: Robot, end: float) -> None:
        import httpx

        async with httpx.AsyncClient(
            base_url=self.sys.base, timeout=60,
            headers={"Authorization": f"Bearer {self.sys.api_key}"},
        ) as c:  # fmt: skip
            while time.monotonic() < end and not self.stop_flag.is_set():
                await self.paused.wait()
                if r.index in self.hold:
                    await asyncio.sleep(0.2)
                    continue
                try:
                    await self.one_session(c, r, end)
                except httpx.HTTPError as exc:  # the server is down (chaos): try again
                    self.errors[f"driver: {type(exc).__name__}"] += 1
                    await asyncio.sleep(1.0)

    async def one_session(self, c: Any, r: Robot, end: float) -> str | None:
        body = {"patient_id": r.patient_id, "exercise_id": self.sys.exercise_id, "robot_id": r.id}
        resp = await self.timed(c, self.driver_lat, "create", "POST", "/api/v1/sessions", json=body)
        if resp is None or resp.status_code != 201:
            await asyncio.sleep(1.0)
            return None
        sid = resp.json()["id"]
        r.sessions.append(sid)
        refusals, started = 0, False
        give_up = time.monotonic() + 120.0
        while refusals < 8 and time.monotonic() < give_up:
            try:
                link = await c.get(f"/api/v1/robots/{r.id}/link")
            except Exception:
                await asyncio.sleep(1.0)
                continue
            state = link.json().get("state") if link.status_code == 200 else None
            if state in ("holding", "estopped", "armed"):
                await self.timed(c, self.driver_lat, "arm", "POST", f"/api/v1/sessions/{sid}/arm")
            resp = await self.timed(c, self.driver_lat, "start", "POST",
                                    f"/api/v1/sessions/{sid}/start")  # fmt: skip
            if resp is not None and resp.status_code == 200:
                started = True
                break
            with contextlib.suppress(Exception):  # an answer lost with a killed server
                if (await c.get(f"/api/v1/sessions/{sid}")).json()["status"] != "planned":
                    started = True
                    break
            refusals += resp is not None
            await asyncio.sleep(1.0)
        if not started:
            self.start_refused += 1
            await self.end(c, sid, "abort")
            self.outcomes["start_refused"] += 1
            return sid
        status = "running"
        while time.monotonic() < end and not self.stop_flag.is_set():
            await asyncio.sleep(1.0)
            try:
                resp = await c.get(f"/api/v1/sessions/{sid}")
            except Exception:
                continue
            if resp.status_code != 200:
                continue
            status = resp.json()["status"]
            if status in TERMINAL or status == "paused":
                break
        if status == "paused":  # a protective stop: what caused it, then end the session
            for cause in await self.stop_cause(c, sid):
                self.stop_causes[cause] += 1
            await self.end(c, sid)
            self.outcomes["stopped_protective"] += 1
        elif status in TERMINAL:
            self.outcomes[status] += 1
        else:  # the run ended while the exercise was still going: the therapist stops it
            await self.end(c, sid)
            self.outcomes["stopped_at_end"] += 1
        return sid

    async def end(self, c: Any, sid: str, action: str = "stop") -> None:
        """The therapist stops the session (retried while the server is down)."""
        for _ in range(60):
            url = f"/api/v1/sessions/{sid}/{action}"
            r = await self.timed(c, self.driver_lat, action, "POST", url)
            if r is not None and r.status_code < 500:
                return
            await asyncio.sleep(1.0)

    @staticmethod
    async def stop_cause(c: Any, sid: str) -> list[str]:
        r = await c.get(f"/api/v1/sessions/{sid}/events", params={"limit": 200})
        if r.status_code != 200:
            return ["?"]
        out = []
        for ev in r.json()["items"]:
            if ev["kind"] == "stop" and ev["source"] == "robot":
                out += list((ev.get("data") or {}).get("alarms") or ["unnamed"])
        return out or ["unnamed"]

    # -------------------------------------------------------------- console users

    async def user(self, k: int, end: float) -> None:
        import httpx

        rng = random.Random(k)
        async with httpx.AsyncClient(base_url=self.sys.base, timeout=60) as c:
            await self.login(c)
            await asyncio.sleep(rng.uniform(0, self.think[1]))
            while time.monotonic() < end and not self.stop_flag.is_set():
                await self.paused.wait()
                sessions = self.running_sessions()
                pick = rng.random()
                if pick < 0.25:
                    await self.timed(c, self.lat, "patients", "GET", "/api/v1/patients")
                elif pick < 0.45 and sessions:
                    sid = rng.choice(sessions)
                    await self.timed(c, self.lat, "session", "GET", f"/api/v1/sessions/{sid}")
                elif pick < 0.7 and sessions:
                    sid = rng.choice(sessions)
                    await self.timed(c, self.lat, "telemetry_window", "GET",
                                     f"/api/v1/sessions/{sid}/telemetry",
                                     params={"max_points": 500})  # fmt: skip
                elif pick < 0.85:
                    await self.timed(c, self.lat, "dashboard_robots", "GET", "/api/v1/robots")
                else:
                    await self.timed(c, self.lat, "dashboard_sessions", "GET",
                                     "/api/v1/sessions", params={"limit": 20})  # fmt: skip
                await asyncio.sleep(rng.uniform(*self.think))

    # -------------------------------------------------------------- live viewers

    async def viewer(self, k: int, end: float) -> None:
        import httpx
        import websockets

        robot = self.sys.robots[k % len(self.sys.robots)]
        counts = {"messages": 0, "telemetry_samples": 0, "connects": 0}
        self.live.append(counts)
        async with httpx.AsyncClient(base_url=self.sys.base, timeout=60) as c:
            cookie = await self.login(c)
        url = f"ws://127.0.0.1:{self.sys.port}/api/v1/live/robots/{robot.id}"
        headers = {"Cookie": cookie, "Origin": self.sys.base}
        while time.monotonic() < end and not self.stop_flag.is_set():
            try:
                async with websockets.connect(url, additional_headers=headers,
                                              open_timeout=30, max_size=2**22) as ws:  # fmt: skip
                    counts["connects"] += 1
                    while time.monotonic() < end and not self.stop_flag.is_set():
                        try:
                            raw = await asyncio.wait_for(ws.recv(), timeout=1.0)
                        except TimeoutError:
                            continue
                        counts["messages"] += 1
                        msg = json.loads(raw)
                        if msg.get("type") == "telemetry":
                            counts["telemetry_samples"] += len(msg.get("seq") or [])
            except Exception:
                await asyncio.sleep(1.0)  # the server is down (chaos) or the stream ended

    # -------------------------------------------------------------- memory

    async def sample_rss(self, every: float, end: float) -> None:
        while not self.stop_flag.is_set():
            self.rss_once()
            if time.monotonic() >= end:
                return
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self.stop_flag.wait(), timeout=every)

    def rss_once(self) -> None:
        t = time.monotonic() - self.t0
        if self.sys.server is not None and self.sys.server.poll() is None:
            v = rss_mb(self.sys.server.pid)
            if v is not None:
                self.rss["server"].append((t, v))
        vals = [rss_mb(r.proc.pid) for r in self.sys.robots if r.proc and r.proc.poll() is None]
        got = [v for v in vals if v is not None]
        if got:
            self.rss["controllers"].append((t, sum(got) / len(got)))

    # -------------------------------------------------------------- figures

    def api_metrics(self) -> dict[str, Any]:
        every = [x for v in self.lat.values() for x in v]
        out: dict[str, Any] = {
            "api_requests": len(every),
            "api_p50_ms": pct(every, 50),
            "api_p99_ms": pct(every, 99),
            "api_max_ms": pct(every, 100),
            "api_rps": round(len(every) / max(time.monotonic() - self.t0, 1e-9), 1),
        }
        minutes: dict[int, list[float]] = defaultdict(list)
        for t, ms in self.lat_at:
            minutes[int(t // 60)].append(ms)
        out["api_p99_ms_by_minute"] = [pct(minutes[m], 99) for m in sorted(minutes)]
        for k in sorted(self.lat):
            out[f"api_{k}_p50_ms"] = pct(self.lat[k], 50)
            out[f"api_{k}_p99_ms"] = pct(self.lat[k], 99)
        for k in ("start", "stop", "arm", "login"):
            if self.driver_lat.get(k):
                out[f"driver_{k}_p50_ms"] = pct(self.driver_lat[k], 50)
                out[f"driver_{k}_p99_ms"] = pct(self.driver_lat[k], 99)
        return out


def count_sessions(system: System, sessions: list[str], recorded: dict[str, int],
                   rate_hz: float) -> dict[str, Any]:  # fmt: skip
    """Stored telemetry of ``sessions`` by sequence against what the controllers recorded."""
    lost = gaps = total = unknown = 0
    rates: list[float] = []
    missed = expected = 0
    for sid in sessions:
        ch = system.chunks(sid)
        stored, bad = system.coverage(ch)
        gaps += bad
        total += stored
        if sid in recorded:
            lost += max(0, recorded[sid] - stored)
        elif stored:
            unknown += 1
        if len(ch) >= 2 and stored > rate_hz:  # the loop rate over the session's telemetry
            span = ch[-1][4] - ch[0][3]
            if span > 0:
                rates.append((stored - 1) / span)
                exp = round(span * rate_hz) + 1
                expected += exp
                missed += max(0, exp - stored)
    return {
        "lost_samples": lost + gaps,
        "gaps_or_overlaps": gaps,
        "samples_total": total,
        "sessions_without_controller_count": unknown,
        "loop_rate_hz_mean": round(float(np.mean(rates)), 1) if rates else 0.0,
        "loop_rate_hz_min": round(float(np.min(rates)), 1) if rates else 0.0,
        "missed_tick_fraction": round(missed / expected, 4) if expected else 0.0,
    }


def soak(
    robots: int = 20,
    seconds: float = 600.0,
    users: int = 50,
    viewers: int = 20,
    *,
    reps: int = 6,
    rss_every: float = 10.0,
    think: tuple[float, float] = (0.5, 1.5),
    database_url: str | None = None,
    redis_url: str | None = None,
    rate_hz: float = RATE_HZ,
    robot_kind: str = "twin",
) -> dict[str, Any]:
    notes: list[str] = []
    load_start = loadavg()
    with tempfile.TemporaryDirectory(prefix="pneumarm-soak-") as tmp:
        system = System(Path(tmp), robots, database_url=database_url, redis_url=redis_url,
                        rate_hz=rate_hz, robot_kind=robot_kind)  # fmt: skip
        try:
            system.start_server()
            t_boot = time.monotonic()
            system.boot_controllers()
            boot_s = time.monotonic() - t_boot
            say(f"server and {robots} controllers up in {boot_s:.0f} s (load {loadavg()})")
            system.make_fixtures(reps)
            load = Load(system, users, viewers, think)
            load.t0 = time.monotonic()
            loads: list[str] = [load_start]

            async def main() -> None:
                end = time.monotonic() + seconds
                tasks = [asyncio.create_task(load.drive(r, end)) for r in system.robots]
                tasks += [asyncio.create_task(load.user(k, end)) for k in range(users)]
                tasks += [asyncio.create_task(load.viewer(k, end)) for k in range(viewers)]
                rss = asyncio.create_task(load.sample_rss(rss_every, end))
                await asyncio.sleep(seconds / 2)
                loads.append(loadavg())
                for res in await asyncio.gather(*tasks, return_exceptions=True):
                    if isinstance(res, BaseException):
                        load.errors[f"task failed: {type(res).__name__}: {res}"[:200]] += 1
                load.stop_flag.set()
                await rss
                loads.append(loadavg())

            say(f"load for {seconds:g} s: {robots} robots, {users} users, {viewers} viewers")
            asyncio.run(main())
            say(f"load done (load {loadavg()}); stopping the controllers, counting")
            load.rss_once()
            run_s = time.monotonic() - load.t0
            for r in system.robots:  # graceful: valves closed, the spool delivered
                if r.proc is not None:
                    r.proc.terminate()
            for r in system.robots:
                system.stop_controller(r)
            replays = system.drain_spools(system.robots)
            recorded = system.recorded()
            sessions = [s for r in system.robots for s in r.sessions]
            counts = count_sessions(system, sessions, recorded, rate_hz)
        finally:
            system.close()
            keep = os.environ.get("PNEUMARM_SOAK_KEEP")
            if keep:  # the logs, spools and database of the run, for a post-mortem
                import shutil

                shutil.copytree(tmp, keep, dirs_exist_ok=True)
    srv, ctl = load.rss["server"], load.rss["controllers"]
    half = [p for p in srv if p[0] >= run_s / 2]
    metrics: dict[str, Any] = {
        "robots": robots,
        "robot_kind": robot_kind,
        "users": users,
        "viewers": viewers,
        "minutes": round(seconds / 60, 2),
        "rate_hz": rate_hz,
        "lost_samples": counts["lost_samples"],
        "samples_total": counts["samples_total"],
        "sessions": len(sessions),
        "sessions_completed": load.outcomes.get("completed", 0),
        "sessions_stopped_protective": load.outcomes.get("stopped_protective", 0),
        "sessions_stopped_at_end": load.outcomes.get("stopped_at_end", 0),
        "sessions_aborted": load.outcomes.get("aborted", 0),
        "sessions_stopped_other": load.outcomes.get("stopped", 0),
        "sessions_start_refused": load.outcomes.get("start_refused", 0),
        "protective_stop_causes": dict(sorted(load.stop_causes.items())),
        **{k: v for k, v in counts.items() if k not in ("lost_samples", "samples_total")},
        **load.api_metrics(),
        "api_errors": dict(load.errors),
        "api_error_samples": load.error_samples,
        "live_messages_per_viewer_min": min((v["messages"] for v in load.live), default=0),
        "live_messages_per_viewer_mean": round(
            float(np.mean([v["messages"] for v in load.live])), 1) if load.live else 0.0,
        "live_telemetry_samples_per_viewer_mean": round(
            float(np.mean([v["telemetry_samples"] for v in load.live])), 1) if load.live else 0.0,
        "rss_server_mb_start": round(srv[0][1], 1) if srv else 0.0,
        "rss_server_mb_end": round(srv[-1][1], 1) if srv else 0.0,
        "rss_server_mb_max": round(max(p[1] for p in srv), 1) if srv else 0.0,
        "rss_slope_mb_per_min": round(slope_per_min(srv), 3),
        "rss_slope_second_half_mb_per_min": round(slope_per_min(half), 3),
        "rss_controller_mb_start": round(ctl[0][1], 1) if ctl else 0.0,
        "rss_controller_mb_end": round(ctl[-1][1], 1) if ctl else 0.0,
        "rss_controller_slope_mb_per_min": round(slope_per_min(ctl), 3),
        "rss_server_series_mb": [round(p[1], 1) for p in srv],
        "controllers_online_after_s": round(boot_s, 1),
        "spool_replay_restarts": replays,
        "load_avg_start_mid_end": loads,
        "goal_no_loss": counts["lost_samples"] == 0
        and counts["sessions_without_controller_count"] == 0,
        "goal_api_p99_lt_100ms": load.api_metrics()["api_p99_ms"] < 100 if users else None,
    }
    who = (
        f"{robots} controllers at {rate_hz:g} Hz (twin + runtime + link each, sleeping to each"
        " tick)"
        if robot_kind == "twin"
        else f"{robots} protocol robots at 500 Hz in one process (benchmarks/protocol_robots.py:"
        " the robot link's real traffic, no twin or controller)"
    )
    notes.append(
        f"everything on this machine's {os.cpu_count()} cores: server, {who}, the load"
        f" generator; load average (1/5/15 min) at start, middle, end: {' | '.join(loads)}"
    )
    notes.append(
        "loop rate = stored samples / telemetry time span per session (a missed deadline is a"
        " skipped tick, so missed_tick_fraction is the share of 500 Hz ticks that did not run);"
        " protective stops of the loaded controllers (e.g. loop_overrun) are the controller's"
        " own safety rule and end the session as stopped"
    )
    notes.append("RSS from /proc/PID/status VmRSS every"
                 f" {rss_every:g} s; slope = least squares over the run")  # fmt: skip
    return {"name": "soak", "metrics": metrics, "notes": [*notes, "no peer: a system test"]}


def run(quick: bool = False) -> dict[str, Any]:
    if quick:
        return soak(2, 15.0, 2, 1, reps=1, rss_every=2.0)
    return soak(20, 600.0, 50, 20)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=20)
    p.add_argument("--minutes", type=float, default=10.0)
    p.add_argument("--users", type=int, default=50)
    p.add_argument("--viewers", type=int, default=20)
    p.add_argument("--reps", type=int, default=6)
    p.add_argument("--rate", type=float, default=RATE_HZ)
    p.add_argument("--robot-kind", choices=ROBOT_KINDS, default="twin",
                   help="twin: one `pneumarm controller --sim` per robot; protocol: the robots'"
                   " link traffic from one process (benchmarks/protocol_robots.py)")
    p.add_argument("--database-url", default=None)
    p.add_argument("--redis-url", default=None)
    p.add_argument("--name", default="soak", help="block name in docs/benchmarks.md")
    p.add_argument("--write-docs", action="store_true")
    p.add_argument("--check", action="store_true", help="exit 1 unless 0 lost samples")
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    res = soak(a.robots, a.minutes * 60, a.users, a.viewers, reps=a.reps, rate_hz=a.rate,
               database_url=a.database_url, redis_url=a.redis_url,
               robot_kind=a.robot_kind)  # fmt: skip
    res["name"] = a.name
    finish_cli(res, "soak", argv, t0, a.write_docs, bool(res["metrics"]["goal_no_loss"]), a.check)


if __name__ == "__main__":
    main()
