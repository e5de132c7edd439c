"""Telemetry: idempotent and overlapping ingest, small-batch merging, auth (robot token or
admin), validation, time-window queries with LTTB (<= max_points, extremes kept)."""

from __future__ import annotations

import uuid
from typing import Any

import numpy as np
import pytest
from clinical_factories import batch, fields, make_exercise, make_patient, make_session, ok, problem

from backend.telemetry.codec import SampleBlock
from backend.telemetry.service import CHUNK_MAX, load_block, query_window, store_batch
from backend.telemetry.synthetic import synthetic_session

URL = "/api/v1/sessions"


def _running(c: Any, **over: Any) -> dict[str, Any]:
    p, e = make_patient(c), make_exercise(c)
    s = make_session(c, p["id"], e["id"], **over)
    return ok(c.post(f"{URL}/{s['id']}/start"))  # type: ignore[no-any-return]


def _robot(app: Any, clinic_id: uuid.UUID, serial: str) -> tuple[str, str]:
    from backend.robots.schemas import RobotCreate
    from backend.robots.service import create_robot

    with app.state.db.writer() as s:
        robot, token = create_robot(s, clinic_id, RobotCreate(serial=serial))
        s.commit()
        return str(robot.id), token


def _ramp(seq_start: int, n: int) -> dict[str, Any]:
    return batch(seq_start, n, q_shoulder=[(seq_start + i) * 1e-3 for i in range(n)])


def test_ingest_is_idempotent_and_handles_overlap_and_gaps(clients: Any) -> None:
    c = clients.a_admin
    s = _running(c)
    t_url = f"{URL}/{s['id']}/telemetry"
    r = ok(c.post(t_url, json=_ramp(0, 100)))
    assert (r["received"], r["stored"], r["duplicates"], r["through_seq"]) == (100, 100, 0, 99)
    r = ok(c.post(t_url, json=_ramp(0, 100)))  # a replay after a reconnect
    assert (r["stored"], r["duplicates"]) == (0, 100)
    r = ok(c.post(t_url, json=_ramp(50, 100)))  # overlaps half
    assert (r["stored"], r["duplicates"], r["through_seq"]) == (50, 50, 149)
    r = ok(c.post(t_url, json=_ramp(300, 50)))  # arrives before 150..299 (gap)
    assert (r["stored"], r["through_seq"], r["max_seq"]) == (50, 149, 349)
    r = ok(c.post(t_url, json=_ramp(140, 170)))  # fills the gap, overlaps both sides
    assert (r["stored"], r["duplicates"], r["through_seq"]) == (150, 20, 349)
    w = ok(c.get(t_url, params={"channels": "q_shoulder", "max_points": 10_000}))
    series = w["channels"][0]
    assert w["samples"] == 350 and len(series["t"]) == 350
    np.testing.assert_allclose(series["v"], np.arange(350) * 1e-3, atol=1e-5)
    np.testing.assert_allclose(series["t"], np.arange(350) / 500.0, atol=1e-6)
    assert ok(c.get(f"{URL}/{s['id']}"))["telemetry_samples"] == 350
    stats = ok(c.get(f"{t_url}/stats"))
    assert stats["samples"] == 350 and stats["stored_bytes"] > 0
    # each fresh run is a small chunk of its own until a run of them reaches CHUNK_MAX
    assert stats["chunks"] == 4, stats


def test_small_batches_fill_chunks(app: Any, clients: Any) -> None:
    s = _running(clients.a_admin)
    sid = uuid.UUID(s["id"])
    from backend.models.clinical import TherapySession

    with app.state.db.writer() as db:
        cid = db.get(TherapySession, sid).clinic_id
        full = synthetic_session(10.0, seed=5)  # 5000 samples
        for k in range(0, full.n, 100):
            m = np.zeros(full.n, dtype=bool)
            m[k : k + 100] = True
            store_batch(db, sid, full.select(m), clinic_id=cid)
        db.commit()
        from backend.telemetry.repository import ChunkRepository

        chunks, samples, *_ = ChunkRepository(db, cid).stats(sid)
        assert samples == full.n
        # small chunks are compacted into full ones as soon as a run of them reaches
        # CHUNK_MAX: only the tail (fewer than CHUNK_MAX samples) is left in small chunks
        sizes = [c.n for c in ChunkRepository(db, cid).near(sid, 0, full.n, CHUNK_MAX)]
        assert sizes[:2] == [CHUNK_MAX, CHUNK_MAX] and sum(sizes[2:]) == full.n - 2 * CHUNK_MAX
        assert chunks == len(sizes)
        back = load_block(db, cid, sid)
        np.testing.assert_array_equal(back.seq, full.seq)
        for k, v in full.values.items():
            assert np.max(np.abs(back.values[k] - v)) < 0.01, k


def test_nan_and_missing_channels(clients: Any) -> None:
    c = clients.a_admin
    s = _running(c)
    t_url = f"{URL}/{s['id']}/telemetry"
    ok(c.post(t_url, json=batch(0, 4, q_elbow=[1.0, None, 1.2, 1.3], p_sh_flex=[None] * 4)))
    ok(c.post(t_url, json=batch(4, 2, q_shoulder=[0.1, 0.2])))  # other channels: new chunk
    w = ok(c.get(t_url, params={"channels": "q_elbow,q_shoulder,p_sh_flex"}))
    got = {ch["name"]: ch for ch in w["channels"]}
    assert "p_sh_flex" not in got  # never measured
    assert got["q_elbow"]["v"] == pytest.approx([1.0, 1.2, 1.3])  # NaN skipped
    assert got["q_shoulder"]["v"] == pytest.approx([0.1, 0.2])
    assert got["q_elbow"]["min"] == pytest.approx(1.0) and got["q_elbow"]["max"] == 1.3


def test_validation_names_the_field(clients: Any) -> None:
    c = clients.a_admin
    s = _running(c)
    t_url = f"{URL}/{s['id']}/telemetry"
    assert "body.channels.bogus" in fields(
        problem(c.post(t_url, json=batch(0, 2, bogus=[1, 2])), 422)
    )
    p = problem(c.post(t_url, json=batch(0, 2, q_elbow=[1.0])), 422)
    assert "body.channels" in fields(p) and "q_elbow" in str(p)
    text = '{"seq_start": 0, "t": [0, 0.002], "channels": {"q_elbow": [1, Infinity]}}'
    p = problem(c.post(t_url, content=text, headers={"Content-Type": "application/json"}), 422)
    assert "body.channels.q_elbow.1" in fields(p)
    assert "body.t" in fields(problem(c.post(t_url, json={"seq_start": 0, "t": []}), 422))
    q = problem(c.get(t_url, params={"channels": "q_elbow,nope"}), 422)
    assert q["field"] == "query.channels"
    assert problem(c.get(t_url, params={"t_from": 5, "t_to": 1}), 422)["field"] == "query.t_to"


def test_who_may_write(app: Any, clients: Any, world: Any) -> None:
    rid, token = _robot(app, world.a.id, "A-ROBOT-1")
    _, other_token = _robot(app, world.a.id, "A-ROBOT-2")
    _, b_token = _robot(app, world.b.id, "B-ROBOT-1")
    # started without a robot, then bound to it (starting a session with a robot needs the
    # robot's live link, issue 5)
    s = _running(clients.a_admin)
    from backend.models.clinical import TherapySession

    with app.state.db.writer() as db:
        db.get(TherapySession, uuid.UUID(s["id"])).robot_id = uuid.UUID(rid)
        db.commit()
    t_url = f"{URL}/{s['id']}/telemetry"
    from backend_testkit import make_client

    robot = make_client(app, "robot")
    robot.headers["Authorization"] = f"Bearer {token}"
    assert ok(robot.post(t_url, json=_ramp(0, 10)))["stored"] == 10
    for tok in (other_token, b_token):  # another robot's (or clinic's) session: not found
        robot.headers["Authorization"] = f"Bearer {tok}"
        problem(robot.post(t_url, json=_ramp(10, 10)), 404)
    robot.headers["Authorization"] = "Bearer rt_0000_bad"
    problem(robot.post(t_url, json=_ramp(10, 10)), 401)
    problem(clients.a_therapist.post(t_url, json=_ramp(10, 10)), 403)
    problem(clients.a_key.post(t_url, json=_ramp(10, 10)), 403)
    problem(clients.b_admin.post(t_url, json=_ramp(10, 10)), 404)
    # reading is for the clinic's users and keys
    assert ok(clients.a_key.get(t_url))["samples"] == 10
    problem(clients.b_key.get(t_url), 404)
    # a planned session takes no telemetry
    p, e = make_patient(clients.a_admin), make_exercise(clients.a_admin)
    planned = make_session(clients.a_admin, p["id"], e["id"])
    problem(clients.a_admin.post(f"{URL}/{planned['id']}/telemetry", json=_ramp(0, 5)), 409)


def test_window_and_lttb(app: Any, clients: Any) -> None:
    s = _running(clients.a_admin)
    sid = uuid.UUID(s["id"])
    from backend.models.clinical import TherapySession

    full = synthetic_session(60.0, seed=6)  # 30 000 samples
    spike_i = 12_345
    full.values["q_elbow"][spike_i] = 2.7  # one-sample spike must survive downsampling
    with app.state.db.writer() as db:
        cid = db.get(TherapySession, sid).clinic_id
        store_batch(db, sid, full, clinic_id=cid)
        db.commit()
    c = clients.a_therapist
    t_url = f"{URL}/{s['id']}/telemetry"
    w = ok(c.get(t_url, params={"max_points": 500}))
    assert [ch["name"] for ch in w["channels"]] == [
        "q_ref_shoulder",
        "q_shoulder",
        "q_ref_elbow",
        "q_elbow",
    ]
    assert w["samples"] == full.n
    elbow = w["channels"][3]
    assert len(elbow["t"]) <= 500 and elbow["downsampled"] is True
    assert elbow["t"][0] == pytest.approx(full.t[0], abs=1e-6)
    assert elbow["t"][-1] == pytest.approx(full.t[-1], abs=1e-6)
    assert max(elbow["v"]) == pytest.approx(2.7, abs=1e-5) == elbow["max"]
    assert min(elbow["v"]) == pytest.approx(elbow["min"], abs=1e-9)
    w = ok(
        c.get(
            t_url,
            params={
                "t_from": 10.0,
                "t_to": 20.0,
                "channels": "p_el_ext,u_sh_flex",
                "max_points": 300,
            },
        )
    )
    assert w["samples"] == pytest.approx(5000, abs=2)
    for ch in w["channels"]:
        assert 2 <= len(ch["t"]) <= 300
        assert ch["t"][0] >= 10.0 and ch["t"][-1] <= 20.0
    empty = ok(c.get(t_url, params={"t_from": 1000.0}))
    assert empty["samples"] == 0 and empty["channels"] == []
    # service-level: the same answer without HTTP
    with app.state.db.reader() as db:
        win = query_window(db, cid, sid, channels=["q_shoulder"], max_points=100)
        assert len(win.channels[0].t) == 100


def test_summary_on_completion(app: Any, clients: Any) -> None:
    c = clients.a_admin
    s = _running(c)
    sid = uuid.UUID(s["id"])
    from backend.models.clinical import TherapySession

    with app.state.db.writer() as db:
        cid = db.get(TherapySession, sid).clinic_id
        store_batch(db, sid, synthetic_session(20.0, seed=7), clinic_id=cid)
        db.commit()
    done = ok(c.post(f"{URL}/{s['id']}/complete"))
    summ = done["summary"]
    assert summ["samples"] == 10_000 and summ["duration_s"] == pytest.approx(20.0, abs=0.01)
    assert set(summ["rom_rad"]) == {"shoulder_min", "shoulder_max", "elbow_min", "elbow_max"}
    # late telemetry (spool flushed after the stop) marks the summary stale
    late = SampleBlock(
        np.arange(20_000, 20_010), 40.0 + np.arange(10) / 500.0, {"q_shoulder": np.zeros(10)}
    )
    with app.state.db.writer() as db:
        store_batch(db, sid, late, clinic_id=cid)
        db.commit()
    assert ok(c.get(f"{URL}/{s['id']}"))["summary"]["stale"] is True


def test_channels_catalogue(clients: Any) -> None:
    chans = ok(clients.a_key.get("/api/v1/telemetry/channels"))
    names = [c["name"] for c in chans]
    assert "q_shoulder" in names and "seq" not in names and "t" not in names
    assert all(c["quantum"] > 0 and c["unit"] for c in chans)


def test_merge_with_a_channel_not_measured_in_the_previous_chunk(app: Any, clients: Any) -> None:
    """A batch longer than a chunk whose last piece never measured a channel, then a batch
    that continues it and does measure it, then one that measures it no more and makes the
    run of small chunks reach CHUNK_MAX: compacted into one chunk, nothing lost."""
    s = _running(clients.a_admin)
    sid = uuid.UUID(s["id"])
    from backend.models.clinical import TherapySession

    n1, n2 = CHUNK_MAX + 10, 10
    p1 = np.full(n1, np.nan)
    p1[3] = 1000.0  # measured once, in the first piece only
    first = SampleBlock(np.arange(n1), np.arange(n1) / 500.0,
                        {"q_shoulder": np.zeros(n1), "p_sh_flex": p1})  # fmt: skip
    p2 = np.full(n2, np.nan)
    p2[5] = 2000.0
    second = SampleBlock(np.arange(n1, n1 + n2), np.arange(n1, n1 + n2) / 500.0,
                         {"q_shoulder": np.ones(n2), "p_sh_flex": p2})  # fmt: skip
    with app.state.db.writer() as db:
        cid = db.get(TherapySession, sid).clinic_id
        assert store_batch(db, sid, first, clinic_id=cid).chunks_created == 2
        r = store_batch(db, sid, second, clinic_id=cid)
        assert (r.chunks_created, r.chunks_extended, r.stored) == (1, 0, n2)
        n3 = CHUNK_MAX - 20  # 10 + 10 + n3 = CHUNK_MAX
        s3 = np.arange(n1 + n2, n1 + n2 + n3)
        third = SampleBlock(s3, s3 / 500.0, {"q_shoulder": np.full(n3, 2.0)})
        r = store_batch(db, sid, third, clinic_id=cid)
        assert (r.chunks_created, r.chunks_extended, r.stored) == (1, 2, n3)
        assert set(third.values) == {"q_shoulder"}  # the caller's batch is not modified
        db.commit()
        back = load_block(db, cid, sid)
    assert back.n == n1 + n2 + n3
    np.testing.assert_array_equal(back.seq, np.arange(back.n))
    p = back.values["p_sh_flex"]
    assert p[3] == pytest.approx(1000.0) and p[n1 + 5] == pytest.approx(2000.0)
    assert int(np.isnan(p).sum()) == n1 + n2 + n3 - 2
    q = back.values["q_shoulder"]
    assert q[n1 - 1] == 0.0 and q[n1] == pytest.approx(1.0) and q[-1] == pytest.approx(2.0)
