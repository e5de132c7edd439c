"""Measure telemetry storage on a realistic 30 min session (size and speed, for the report).

    .venv/bin/python -m backend.telemetry.measure [--minutes 30] [--batch 250] [--json]
        [--database-url URL]

Builds a fresh database (SQLite in a temporary directory unless ``--database-url`` names an
empty PostgreSQL database), one clinic, patient, exercise and running session, then:

1. ingests ``minutes`` of synthetic 500 Hz telemetry (:mod:`backend.telemetry.synthetic`, every
   channel: 26 data channels) in robot-sized batches of ``--batch`` samples, one commit each;
2. reports stored blob bytes per sample (and the database file size per sample on SQLite);
3. times the downsampled query of the whole session (``GET /sessions/{id}/telemetry``
   through the real app and an API key, default 4 channels and all 26, ``max_points`` 1000),
   median of 5 runs after one warm-up, and the service call alone.

Timings depend on the machine and its load (reported as ``load_average_1min``); wall-clock and
process-CPU times are both given; they are reported, never asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["measure"]


def _median_ms(fn: Any, runs: int = 5) -> tuple[float, float]:
    """Median wall-clock and process-CPU milliseconds of ``fn()`` (after one warm-up). The CPU
    figure counts every thread of this process, so it is less sensitive to other load."""
    fn()
    wall, cpu = [], []
    for _ in range(runs):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
    return statistics.median(wall), statistics.median(cpu)


def measure(
    minutes: float = 30.0, batch: int = 250, database_url: str | None = None
) -> dict[str, Any]:
    from fastapi.testclient import TestClient

    from backend.api_keys.service import create_api_key
    from backend.core.migrate import upgrade
    from backend.core.security import SCOPES
    from backend.core.settings import Settings
    from backend.main import create_app
    from backend.models.clinical import Exercise, ExerciseVersion, Patient, TherapySession
    from backend.telemetry.channels import DATA_CHANNELS
    from backend.telemetry.repository import ChunkRepository
    from backend.telemetry.service import query_window, store_batch
    from backend.telemetry.synthetic import synthetic_session
    from backend.users.service import get_or_create_clinic

    tmp = Path(tempfile.mkdtemp(prefix="pneumarm-measure-"))
    url = database_url or f"sqlite:///{tmp / 'measure.db'}"
    upgrade(url)
    settings = Settings(mode="dev", data_dir=tmp, database_url=url, auto_migrate=False)
    app = create_app(settings)
    db = app.state.db
    with db.writer() as s:
        clinic = get_or_create_clinic(s, "Measure Clinic")
        cid = clinic.id
        p = Patient(identifier="M-1", given_name="A", family_name="B",
                    birth_date=__import__("datetime").date(1960, 1, 1), sex="female",
                    affected_side="right", diagnosis="", body_mass=70.0, upper_arm_length=0.3,
                    forearm_length=0.33, shoulder_min=-1.9, shoulder_max=1.5, elbow_min=0.0,
                    elbow_max=2.7, max_ee_speed=0.1, clinic_id=cid)  # fmt: skip
        ex = Exercise(name="circle", current_version=1, clinic_id=cid)
        s.add_all([p, ex])
        s.flush()
        v = ExerciseVersion(exercise_id=ex.id, version=1, name="circle", spec={}, mode="passive",
                            controller="pid", clinic_id=cid)  # fmt: skip
        s.add(v)
        s.flush()
        sess = TherapySession(patient_id=p.id, exercise_version_id=v.id, status="running",
                              clinic_id=cid)  # fmt: skip
        s.add(sess)
        _, key = create_api_key(s, cid, "measure", sorted(SCOPES))
        s.commit()
        sid = sess.id
    rate = 500.0
    piece_s = 60.0
    n_total = 0
    ingest_s = 0.0
    ingest_cpu = 0.0
    batches = 0
    pieces = max(1, round(minutes * 60.0 / piece_s))
    for k in range(pieces):
        block = synthetic_session(piece_s, rate, seed=k, seq_start=n_total, t0=n_total / rate)
        for a in range(0, block.n, batch):
            m = np.zeros(block.n, dtype=bool)
            m[a : a + batch] = True
            part = block.select(m)
            t0, c0 = time.perf_counter(), time.process_time()
            with db.writer() as s:
                store_batch(s, sid, part, clinic_id=cid)
                s.commit()
            ingest_s += time.perf_counter() - t0
            ingest_cpu += time.process_time() - c0
            batches += 1
        n_total += block.n
    with db.reader() as s:
        chunks, samples, t_first, t_last, size = ChunkRepository(s, cid).stats(sid)
    out: dict[str, Any] = {
        "database": db.engine.dialect.name,
        "samples": samples,
        "duration_s": (t_last or 0.0) - (t_first or 0.0),
        "data_channels_written": 26,
        "chunks": chunks,
        "blob_bytes": size,
        "blob_bytes_per_sample": size / samples,
        "batches": batches,
        "batch_samples": batch,
        "ingest_ms_per_batch": ingest_s / batches * 1e3,
        "ingest_cpu_ms_per_batch": ingest_cpu / batches * 1e3,
        "ingest_samples_per_s": samples / ingest_s,
    }
    client = TestClient(app)
    client.headers["Authorization"] = f"Bearer {key}"
    t_url = f"/api/v1/sessions/{sid}/telemetry"

    def http(params: dict[str, Any]) -> Any:
        r = client.get(t_url, params=params)
        assert r.status_code == 200, r.text
        return r.json()

    four = {"max_points": 1000}
    every = {"max_points": 1000, "channels": ",".join(DATA_CHANNELS)}
    window = {"max_points": 1000, "t_from": 600.0, "t_to": 660.0}
    for name, params in (("4_channels", four), ("all_channels", every),
                         ("60s_window_4_channels", window)):  # fmt: skip
        wall, cpu = _median_ms(lambda p=params: http(p))
        out[f"http_query_ms_{name}"] = wall
        out[f"http_query_cpu_ms_{name}"] = cpu
    res = http(four)
    out["points_per_channel"] = max(len(c["t"]) for c in res["channels"])
    names = [c["name"] for c in res["channels"]]

    def service() -> None:
        with db.reader() as s:
            query_window(s, cid, sid, channels=names, max_points=1000)

    out["service_query_ms_4_channels"], out["service_query_cpu_ms_4_channels"] = _median_ms(service)
    out["load_average_1min"] = os.getloadavg()[0]
    client.close()
    db.dispose()
    if url.startswith("sqlite"):
        import sqlite3

        dbfile = tmp / "measure.db"
        con = sqlite3.connect(dbfile)
        con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        con.close()
        out["sqlite_file_bytes_per_sample"] = dbfile.stat().st_size / samples
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--batch", type=int, default=250)
    ap.add_argument("--database-url", default=None)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    out = measure(a.minutes, a.batch, a.database_url)
    if a.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k:40s} {v:.4g}" if isinstance(v, float) else f"{k:40s} {v}")


if __name__ == "__main__":
    main()
