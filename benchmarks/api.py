"""Console API at 50 concurrent clients (patient list, session detail) beside bare FastAPI.

The real server (``pneumarm serve``: uvicorn, one worker, SQLite in a fresh data dir seeded with
``backend.demo.seed``) and a bare FastAPI app with one trivial JSON endpoint run as separate
processes on 127.0.0.1, each on a random free port, with the same uvicorn settings. A small
asyncio HTTP/1.1 keep-alive load generator (50 connections, bounded by count and time) drives,
in the same run: GET /api/v1/patients (logged in as the demo therapist: the session cookie
checked against the principal cache, the list query, the audit entry committed before the
answer; see the read paths of ``backend.core.readpath``), GET /api/v1/sessions/{id} (the same,
one joined query), then the bare endpoint.

The same client, concurrency and request count drive all three, in interleaved rounds
(:data:`ROUNDS`); every figure is the median over the rounds.

Metrics: ``p50_ms``, ``p99_ms``, ``rps`` (patient list), ``rps_ratio_vs_bare``, the same for the
session detail (``session_*``), and peer ``bare-fastapi`` (``rps``, ``p50_ms``, ``p99_ms``).
Goal (issue 4): p99 < 50 ms and >= 50 % of the bare endpoint's throughput.
"""

from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONCURRENCY = 50
ROUNDS = 3
PASSWORD = "bench-password-long-enough"

BARE_APP = """
import uvicorn
from fastapi import FastAPI
app = FastAPI()
@app.get("/hello")
def hello() -> dict:
    return {"hello": "world"}
uvicorn.run(app, host="127.0.0.1", port=int(__import__("sys").argv[1]), log_level="warning",
            access_log=False, server_header=False)
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_ready(port: int, path: str, proc: subprocess.Popen[bytes], timeout: float = 60) -> None:
    import httpx

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(
                f"server exited: {proc.stderr.read().decode()[-2000:] if proc.stderr else ''}"
            )
        try:
            if httpx.get(f"http://127.0.0.1:{port}{path}", timeout=1).status_code < 500:
                return
        except httpx.TransportError:
            time.sleep(0.1)
    raise RuntimeError(f"server on port {port} not ready after {timeout} s")


def _seed(data_dir: Path) -> None:
    from backend import demo
    from backend.core.db import Database
    from backend.core.migrate import upgrade
    from backend.core.settings import Settings

    settings = Settings(data_dir=data_dir)
    upgrade(settings.resolved_database_url)
    db = Database(settings.resolved_database_url)
    with db.writer() as s:
        demo.seed(s, "Bench Clinic", password=PASSWORD)
        s.commit()
    db.dispose()


async def _load(
    port: int, request: bytes, n_total: int, max_s: float, concurrency: int = CONCURRENCY
) -> dict[str, float]:
    """``concurrency`` keep-alive connections sending ``request`` until ``n_total`` answers or
    ``max_s`` seconds; per-request latency from write to the end of the body."""
    latencies: list[float] = []
    statuses: dict[int, int] = {}
    sent = 0
    t_end = time.perf_counter() + max_s

    async def worker() -> None:
        nonlocal sent
        reader, writer = await asyncio.open_connection("127.0.0.1", port)
        try:
            while sent < n_total and time.perf_counter() < t_end:
                sent += 1
                t0 = time.perf_counter()
                writer.write(request)
                head = await reader.readuntil(b"\r\n\r\n")
                lines = head.decode("latin-1").split("\r\n")
                status = int(lines[0].split()[1])
                length = next(
                    int(line.split(":", 1)[1]) for line in lines
                    if line.lower().startswith("content-length:")
                )  # fmt: skip
                await reader.readexactly(length)
                latencies.append(time.perf_counter() - t0)
                statuses[status] = statuses.get(status, 0) + 1
        finally:
            writer.close()

    t0 = time.perf_counter()
    await asyncio.gather(*(worker() for _ in range(concurrency)))
    wall = time.perf_counter() - t0
    lat = np.asarray(latencies) * 1e3
    ok = statuses.get(200, 0)
    if ok != len(latencies):
        raise RuntimeError(f"non-200 answers during the load: {statuses}")
    return {
        "p50_ms": round(float(np.percentile(lat, 50)), 3),
        "p99_ms": round(float(np.percentile(lat, 99)), 3),
        "rps": round(len(lat) / wall, 1),
        "requests": float(len(lat)),
    }


def _median(runs: list[dict[str, float]]) -> dict[str, float]:
    """Per-key median over rounds (``requests``: the sum)."""
    out = {k: round(float(np.median([r[k] for r in runs])), 3) for k in runs[0]}
    out["requests"] = float(sum(r["requests"] for r in runs))
    return out


def _request(path: str, headers: dict[str, str]) -> bytes:
    lines = [f"GET {path} HTTP/1.1", "Host: 127.0.0.1", "Accept: application/json"]
    lines += [f"{k}: {v}" for k, v in headers.items()]
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


def run(quick: bool = False) -> dict[str, Any]:
    import httpx

    n, max_s = (300, 10.0) if quick else (6000, 30.0)
    procs: list[subprocess.Popen[bytes]] = []
    notes = [
        "one uvicorn worker each, SQLite (WAL) for the console, load generator in the bench "
        "process: the three share the machine's 2 cores, so absolute figures are noisy and the "
        "ratio to the bare endpoint measured in the same run is the comparable number",
    ]
    load_start = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="pneumarm-bench-api-") as tmp:
        data = Path(tmp) / "data"
        _seed(data)
        port, bare_port = _free_port(), _free_port()
        log = (Path(tmp) / "servers.log").open("wb")  # a file: a full pipe would stall them
        env = {**os.environ, "PNEUMARM_DATA_DIR": str(data), "PNEUMARM_MODE": "dev"}
        env.pop("PNEUMARM_DATABASE_URL", None)
        try:
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "pneumarm.cli", "serve", "--host", "127.0.0.1",
                 "--port", str(port), "--log-level", "warning"],
                cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=log))  # fmt: skip
            procs.append(subprocess.Popen(
                [sys.executable, "-c", BARE_APP, str(bare_port)], cwd=ROOT,
                stdout=subprocess.DEVNULL, stderr=log))  # fmt: skip
            _wait_ready(port, "/readyz", procs[0])
            _wait_ready(bare_port, "/hello", procs[1])
            base = f"http://127.0.0.1:{port}"
            with httpx.Client(base_url=base) as c:
                r = c.post(
                    "/api/v1/auth/login",
                    json={"email": "therapist@bench-clinic.example", "password": PASSWORD},
                )
                r.raise_for_status()
                cookie = "; ".join(f"{k}={v}" for k, v in c.cookies.items())
                sessions = c.get("/api/v1/sessions", params={"limit": 1}).json()["items"]
                patients = c.get("/api/v1/patients").json()
            if not sessions:
                raise RuntimeError("the demo seed made no sessions")
            auth = {"Cookie": cookie}
            list_req = _request("/api/v1/patients", auth)
            detail_req = _request(f"/api/v1/sessions/{sessions[0]['id']}", auth)
            bare_req = _request("/hello", {})
            warm = 100 if quick else 500
            targets = {"plist": (port, list_req), "detail": (port, detail_req),
                       "bare": (bare_port, bare_req)}  # fmt: skip
            for target, req in targets.values():
                asyncio.run(_load(target, req, warm, 10.0))
            # ROUNDS interleaved rounds (list, detail, bare, list, ...): a load change on the
            # shared machine hits all three alike; each figure is the median over the rounds
            runs: dict[str, list[dict[str, float]]] = {k: [] for k in targets}
            for _ in range(ROUNDS):
                for key, (target, req) in targets.items():
                    runs[key].append(asyncio.run(_load(target, req, n // ROUNDS, max_s / ROUNDS)))
            plist, detail, bare = (_median(runs[k]) for k in ("plist", "detail", "bare"))
            pairs = zip(runs["plist"], runs["bare"], strict=True)
            per_round = [round(a["rps"] / b["rps"], 3) for a, b in pairs]
            notes.append(
                f"{ROUNDS} interleaved rounds of {n // ROUNDS} requests per endpoint; figures are "
                f"the medians over the rounds (patient-list/bare rps ratio per round: {per_round})"
            )
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                try:
                    p.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    p.kill()
            log.close()
    notes.append(
        f"load average (1 min) at start / end: {load_start:.1f} / {os.getloadavg()[0]:.1f} "
        f"on {os.cpu_count()} cores (other work on the machine competes with all three)"
    )
    ratio = round(plist["rps"] / bare["rps"], 3)
    metrics: dict[str, Any] = {
        "p50_ms": plist["p50_ms"],
        "p99_ms": plist["p99_ms"],
        "rps": plist["rps"],
        "rps_ratio_vs_bare": ratio,
        "session_p50_ms": detail["p50_ms"],
        "session_p99_ms": detail["p99_ms"],
        "session_rps": detail["rps"],
        "session_rps_ratio_vs_bare": round(detail["rps"] / bare["rps"], 3),
        "requests_per_endpoint": int(plist["requests"]),
        "concurrency": CONCURRENCY,
        "patients_listed": int(patients["total"]),
        "goal_p99_lt_50ms": bool(plist["p99_ms"] < 50 and detail["p99_ms"] < 50),
        "goal_ratio_ge_0_5": bool(ratio >= 0.5 and detail["rps"] / bare["rps"] >= 0.5),
    }
    return {
        "name": "api",
        "metrics": metrics,
        "peers": {
            "bare-fastapi": {"rps": bare["rps"], "p50_ms": bare["p50_ms"], "p99_ms": bare["p99_ms"]}
        },
        "notes": notes,
    }


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv)))
