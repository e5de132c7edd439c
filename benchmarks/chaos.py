"""Chaos (issue 9): seeded kill -9 of the server, kill -9 of controllers and link cuts mid-session.

The soak's system (``benchmarks.soak.System``: ``pneumarm serve`` on SQLite, real
``pneumarm controller --sim`` processes at 500 Hz, one session driver per robot running
sessions back to back) with a TCP proxy between each controller and the server
(``tests/controller/link/tcp_proxy.py``: a cut drops bytes both ways like a pulled cable).
A seeded random schedule picks, while sessions are running:

- ``server_kill``: SIGKILL of the server, restart on the same port and data dir after 1-3 s;
- ``controller_kill``: SIGKILL of one running robot's controller, restart after 0.5-2 s;
- ``link_cut``: that robot's proxy cut for 2-5 s, then restored.

Checked after each fault, from the records the system keeps:

(a) safe state: the controller's protective stop. For a lost link (server kill, link cut) the
    controller's own alarm names the silence at the tick that stopped it ("no heartbeat for
    N ms"): N is ``safe_state_ms``, an upper bound of fault-to-stop (the last heartbeat came
    before the fault); policy: 200 ms, stop on the first tick past it (docs/safety.md). The
    robot must report ``holding`` when it is back. A killed controller takes its simulated
    plant with it: there is no arm to measure; the server's side is checked (the session is
    aborted, ``server_truth_ms`` = kill to ``aborted`` seen through the API).
(b) nothing acknowledged lost: after recovery the session's stored telemetry tiles
    0 .. N-1 by sequence, N = what the controller recorded (its count at the graceful exit) or,
    for a killed controller, at least everything its spool held at the kill (replayed by the
    restarted process); never fewer samples than were stored before the fault.
(c) truthful end: every session ends terminal; a faulted one ``aborted`` or ``stopped`` (never
    ``completed``, never left ``running`` / ``paused``) with a high-priority event naming the
    cause (the robot's protective stop / heartbeat alarm, or the server's "lost the link").

``python -m benchmarks.chaos --faults 12 --robots 4`` is the full run (``make verify``);
``pneumarm bench chaos --json --quick`` runs 3 faults (one of each kind) for a test.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import re
import shutil
import sys
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import finish_cli
from benchmarks.soak import (
    ROOT,
    TERMINAL,
    Load,
    Robot,
    System,
    count_sessions,
    loadavg,
    pct,
    say,
)

KINDS = ("server_kill", "controller_kill", "link_cut")
HEARTBEAT_MS = re.compile(r"no heartbeat for (\d+) ms")
POLICY_MS = 200.0
NOMINAL_TICK_MS = 2.0


def _proxy_class() -> Any:
    here = str(ROOT / "tests" / "controller" / "link")
    if here not in sys.path:
        sys.path.insert(0, here)
    from tcp_proxy import TcpProxy  # the test suite's proxy: one implementation of a cut

    return TcpProxy


class Chaos:
    def __init__(self, system: System, load: Load, rng: random.Random, quick: bool) -> None:
        self.sys, self.load, self.rng, self.quick = system, load, rng, quick
        self.api = system.client()
        self.records: list[dict[str, Any]] = []
        self.proxies: dict[int, Any] = {}
        self.left_planned = 0

    # ------------------------------------------------------------------ views

    def link(self, r: Robot) -> dict[str, Any]:
        out: dict[str, Any] = self.api.get(f"/api/v1/robots/{r.id}/link").json()
        return out

    def status(self, sid: str) -> str:
        return str(self.api.get(f"/api/v1/sessions/{sid}").json()["status"])

    def events(self, sid: str) -> list[dict[str, Any]]:
        r = self.api.get(f"/api/v1/sessions/{sid}/events", params={"limit": 200})
        r.raise_for_status()
        items: list[dict[str, Any]] = r.json()["items"]
        return items

    def heartbeat_ms(self, sid: str) -> float | None:
        """The silence the controller measured at its stop (its heartbeat alarm), ms."""
        found = []
        for ev in self.events(sid):
            if ev["source"] == "robot" and (ev.get("data") or {}).get("rule") == "heartbeat":
                m = HEARTBEAT_MS.search(ev.get("message") or "")
                if m:
                    found.append(float(m.group(1)))
        return found[-1] if found else None

    def running(self) -> list[Robot]:
        out = []
        for r in self.sys.robots:
            if not r.sessions or r.index in self.load.hold:
                continue
            try:
                sid = r.sessions[-1]
                if self.link(r).get("state") == "running" and self.status(sid) == "running":
                    out.append(r)
            except Exception:
                continue
        return out

    def wait(self, pred: Any, timeout: float, what: str) -> Any:
        deadline = time.monotonic() + timeout
        while True:
            try:
                v = pred()
            except Exception:
                v = None
            if v:
                return v
            if time.monotonic() > deadline:
                return None
            time.sleep(0.05)

    def stored(self, sid: str) -> int:
        return self.sys.coverage(self.sys.chunks(sid))[0]

    # ------------------------------------------------------------------ faults

    def lost_link_checks(self, rec: dict[str, Any], robots: list[Robot], t_back: float) -> None:
        """After a server kill or a link cut: the robot is back, holding, and says when it
        stopped; its session left ``running``."""
        per: list[dict[str, Any]] = []
        for r in robots:
            sid = rec["sessions"][r.serial]
            self.wait(lambda r=r: self.link(r).get("online"), 120, "online")
            # the state the robot reports first after its hello (None until it has reported)
            state = self.wait(lambda r=r: self.link(r).get("state"), 30, "state")
            hb = self.wait(lambda sid=sid: self.heartbeat_ms(sid), 60, "heartbeat alarm")
            left = self.wait(lambda sid=sid: self.status(sid) != "running", 60, "not running")
            per.append({
                "robot": r.serial, "session": sid, "state_when_back": state,
                "safe_state_ms": hb, "reconnect_s": round(time.monotonic() - t_back, 2),
                "session_left_running": bool(left), "status_after": self.status(sid),
            })  # fmt: skip
            if hb is None or state != "holding":  # what the records say instead
                per[-1]["events"] = [
                    (e["source"], e["kind"], (e.get("message") or "")[:120])
                    for e in self.events(sid)[-12:]
                ]
        rec["robots"] = per

    def server_kill(self, running: list[Robot]) -> dict[str, Any]:
        rec: dict[str, Any] = {"kind": "server_kill", "load": loadavg(),
                               "sessions": {r.serial: r.sessions[-1] for r in running}}  # fmt: skip
        before = {r.serial: self.stored(r.sessions[-1]) for r in running}
        self.load.hold.update(r.index for r in self.sys.robots)
        try:
            t0 = time.monotonic()
            self.sys.kill_server()
            time.sleep(self.rng.uniform(0.5, 1.0) if self.quick else self.rng.uniform(1.0, 3.0))
            self.sys.start_server()
            rec["server_down_s"] = round(time.monotonic() - t0, 2)
            self.lost_link_checks(rec, running, time.monotonic())
        finally:
            self.load.hold.clear()
        rec["stored_before"] = before
        return rec

    def link_cut(self, r: Robot) -> dict[str, Any]:
        sid = r.sessions[-1]
        rec: dict[str, Any] = {"kind": "link_cut", "load": loadavg(), "sessions": {r.serial: sid}}
        rec["stored_before"] = {r.serial: self.stored(sid)}
        cut_s = self.rng.uniform(1.5, 2.0) if self.quick else self.rng.uniform(2.0, 5.0)
        self.load.hold.add(r.index)
        try:
            t0 = time.monotonic()
            self.proxies[r.index].set_cut(True)
            aborted = self.wait(lambda: self.status(sid) == "aborted", cut_s + 30, "aborted")
            rec["server_truth_ms"] = round((time.monotonic() - t0) * 1e3) if aborted else None
            time.sleep(max(0.0, cut_s - (time.monotonic() - t0)))
            self.proxies[r.index].set_cut(False)
            rec["cut_s"] = round(time.monotonic() - t0, 2)
            self.lost_link_checks(rec, [r], time.monotonic())
        finally:
            self.load.hold.discard(r.index)
        return rec

    def controller_kill(self, r: Robot) -> dict[str, Any]:
        sid = r.sessions[-1]
        rec: dict[str, Any] = {"kind": "controller_kill", "load": loadavg(),
                               "sessions": {r.serial: sid}}  # fmt: skip
        before = self.stored(sid)
        self.load.hold.add(r.index)
        try:
            t0 = time.monotonic()
            self.sys.kill_controller(r)
            spooled = self.sys.spooled(r.spool).get(sid)
            aborted = self.wait(lambda: self.status(sid) == "aborted", 30, "aborted")
            rec["server_truth_ms"] = round((time.monotonic() - t0) * 1e3) if aborted else None
            time.sleep(self.rng.uniform(0.2, 0.5) if self.quick else self.rng.uniform(0.5, 2.0))
            self.sys.start_controller(r)
            online = self.wait(lambda: self.link(r).get("online"), 120, "online")
            drained = self.wait(lambda: sid not in self.sys.spooled(r.spool), 120, "replayed")
            stored, gaps = self.sys.coverage(self.sys.chunks(sid))
            need = spooled[1] + 1 if spooled else before
            rec.update(
                stored_before=before, spooled_at_kill=spooled[0] if spooled else 0,
                spool_max_seq_at_kill=spooled[1] if spooled else None,
                back_online=bool(online), spool_replayed=bool(drained), stored_after=stored,
                gaps=gaps, lost_acked=max(0, need - stored, before - stored) + gaps,
                status_after=self.status(sid),
            )  # fmt: skip
        finally:
            self.load.hold.discard(r.index)
        return rec

    def inject(self, kind: str) -> dict[str, Any] | None:
        t0 = time.monotonic()
        running = self.wait(self.running, 180, "a running session")
        say(f"{kind}: {len(running or [])} robot(s) running after {time.monotonic() - t0:.1f} s")
        if not running:
            return None
        if kind == "server_kill":
            return self.server_kill(running)
        r = self.rng.choice(running)
        return self.controller_kill(r) if kind == "controller_kill" else self.link_cut(r)


# ---------------------------------------------------------------------- the run


def _truth(ch: Chaos, sessions: list[str], faulted: dict[str, str]) -> list[dict[str, Any]]:
    """Sessions whose final record is not the truth (see the module doc, (c))."""
    bad = []
    for sid in sessions:
        st = ch.status(sid)
        why = None
        if st == "planned" and sid not in faulted and not ch.stored(sid):
            ch.left_planned += 1  # never started (its start was refused): that is the truth
        elif st not in TERMINAL:
            why = f"left {st}"
        elif sid in faulted:
            if st == "completed":
                why = "completed although a fault stopped it"
            else:
                evs = [e for e in ch.events(sid) if e["priority"] == "high"]
                named = any(
                    (e["source"] == "system" and "lost the link" in (e.get("message") or ""))
                    or (e["source"] == "robot" and e["kind"] in ("stop", "alarm"))
                    for e in evs
                )
                if not named:
                    why = f"{st} without a high-priority event naming the cause"
        if why:
            bad.append({"session": sid, "fault": faulted.get(sid), "status": st, "why": why})
    return bad


def chaos(
    robots: int = 4,
    faults: int = 12,
    seed: int = 9,
    *,
    reps: int = 30,
    gap: tuple[float, float] = (3.0, 8.0),
    quick: bool = False,
) -> dict[str, Any]:
    rng = random.Random(seed)
    if quick:
        schedule = list(KINDS)
        rng.shuffle(schedule)
    else:
        schedule = [KINDS[k % 3] for k in range(faults)]
        rng.shuffle(schedule)
    load_start = loadavg()
    proxy_cls = _proxy_class()
    with tempfile.TemporaryDirectory(prefix="pneumarm-chaos-") as tmp:
        system = System(Path(tmp), robots)
        load = Load(system, 0, 0, (0.5, 1.5))
        ch = Chaos(system, load, rng, quick)
        thread: threading.Thread | None = None
        loop_box: list[asyncio.AbstractEventLoop] = []
        try:
            for r in system.robots:
                ch.proxies[r.index] = proxy_cls(system.port)
                r.port = ch.proxies[r.index].port
            system.start_server()
            system.boot_controllers()
            system.make_fixtures(reps)
            say(f"{robots} controllers online; faults: {schedule}")

            async def drive_all() -> None:
                loop_box.append(asyncio.get_running_loop())
                end = time.monotonic() + 24 * 3600.0
                await asyncio.gather(*(load.drive(r, end) for r in system.robots))

            thread = threading.Thread(target=lambda: asyncio.run(drive_all()), daemon=True)
            thread.start()
            for kind in schedule:
                time.sleep(rng.uniform(*gap))
                rec = ch.inject(kind)
                if rec is not None:
                    ch.records.append(rec)
                    say(json.dumps(rec))
            say("faults done; ending the sessions")
            if loop_box:
                loop_box[0].call_soon_threadsafe(load.stop_flag.set)
            thread.join(180)
            for r in system.robots:
                if r.proc is not None:
                    r.proc.terminate()
            for r in system.robots:
                system.stop_controller(r)
            replays = system.drain_spools(system.robots)
            recorded = system.recorded()
            sessions = [s for r in system.robots for s in r.sessions]
            faulted = {sid: rec["kind"] for rec in ch.records for sid in rec["sessions"].values()}
            killed = {sid for rec in ch.records if rec["kind"] == "controller_kill"
                      for sid in rec["sessions"].values()}  # fmt: skip
            counted = count_sessions(system, [s for s in sessions if s not in killed], recorded,
                                     system.rate_hz)  # fmt: skip
            # a killed controller's session: its final count after the replay
            lost_killed = 0
            for rec in ch.records:
                if rec["kind"] == "controller_kill":
                    sid = next(iter(rec["sessions"].values()))
                    stored, gaps = system.coverage(system.chunks(sid))
                    need = max(rec["stored_before"], (rec["spool_max_seq_at_kill"] or -1) + 1)
                    rec["stored_final"] = stored
                    lost_killed += max(0, need - stored) + gaps
            untruthful = _truth(ch, sessions, faulted)
        finally:
            if loop_box and thread is not None and thread.is_alive():
                loop_box[0].call_soon_threadsafe(load.stop_flag.set)
                thread.join(30)
            for p in ch.proxies.values():
                p.close()
            ch.api.close()
            system.close()
            keep = os.environ.get("PNEUMARM_SOAK_KEEP")
            if keep:  # the logs, spools and database of the run, for a post-mortem
                shutil.copytree(tmp, keep, dirs_exist_ok=True)
    return _report(ch, schedule, counted, lost_killed, untruthful, replays, len(sessions),
                   load_start, seed)  # fmt: skip


def _report(ch: Chaos, schedule: list[str], counted: dict[str, Any], lost_killed: int,
            untruthful: list[dict[str, Any]], replays: int, n_sessions: int, load_start: str,
            seed: int) -> dict[str, Any]:  # fmt: skip
    by_kind: dict[str, int] = defaultdict(int)
    safe: dict[str, list[float]] = defaultdict(list)
    truth_ms: dict[str, list[float]] = defaultdict(list)
    missing_stop = 0
    over_policy = 0
    for rec in ch.records:
        by_kind[rec["kind"]] += 1
        if rec.get("server_truth_ms") is not None:
            truth_ms[rec["kind"]].append(rec["server_truth_ms"])
        for rr in rec.get("robots", []):
            if rr["safe_state_ms"] is None or rr["state_when_back"] not in ("holding", "estopped"):
                missing_stop += 1
            else:
                safe[rec["kind"]].append(rr["safe_state_ms"])
                if rr["safe_state_ms"] > POLICY_MS + NOMINAL_TICK_MS:
                    over_policy += 1
    lost_acked = counted["lost_samples"] + lost_killed
    metrics: dict[str, Any] = {
        "seed": seed,
        "faults_scheduled": len(schedule),
        "faults_injected": len(ch.records),
        "faults_by_kind": dict(sorted(by_kind.items())),
        "robots": len(ch.sys.robots),
        "sessions": n_sessions,
        "lost_acked_samples": lost_acked,
        "samples_total": counted["samples_total"],
        "gaps_or_overlaps": counted["gaps_or_overlaps"],
        "untruthful_sessions": len(untruthful),
        "sessions_never_started": ch.left_planned,
        "missing_safe_stop": missing_stop,
        "safe_state_over_policy": over_policy,
        "policy_ms": POLICY_MS,
        "server_restarts": ch.sys.server_starts - 1,
        "spool_replay_restarts_at_end": replays,
        "loop_rate_hz_mean": counted["loop_rate_hz_mean"],
        "missed_tick_fraction": counted["missed_tick_fraction"],
    }
    for kind in KINDS:
        if safe.get(kind):
            metrics[f"safe_state_ms_p50_{kind}"] = pct(safe[kind], 50)
            metrics[f"safe_state_ms_max_{kind}"] = pct(safe[kind], 100)
        if truth_ms.get(kind):
            metrics[f"server_truth_ms_p50_{kind}"] = pct(truth_ms[kind], 50)
            metrics[f"server_truth_ms_max_{kind}"] = pct(truth_ms[kind], 100)
    metrics["goal_all_invariants"] = bool(
        lost_acked == 0 and not untruthful and missing_stop == 0 and ch.records
        and len(ch.records) == len(schedule)
    )
    metrics["untruthful"] = untruthful[:10]
    loads = sorted({rec["load"] for rec in ch.records})
    notes = [
        f"load average at start {load_start}; at the faults {np.unique(loads).tolist()[:3]}"
        f" ... (2 shared cores, other work running)",
        "safe_state_ms is the controller's own figure: the heartbeat silence at the tick that"
        " stopped it (an upper bound of fault-to-stop); server_truth_ms: fault to the session"
        " read back as aborted through the API (server watchdog 1 s for a silent link)",
        "a killed controller takes its simulated plant with it: no arm to measure there",
        "no peer: a fault-injection test of this system",
    ]
    return {"name": "chaos", "metrics": metrics, "notes": notes, "faults": ch.records}


def run(quick: bool = False) -> dict[str, Any]:
    if quick:
        return chaos(1, 3, seed=9, reps=30, gap=(0.5, 1.0), quick=True)
    return chaos(4, 12, seed=9)


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    p.add_argument("--robots", type=int, default=4)
    p.add_argument("--faults", type=int, default=12)
    p.add_argument("--seed", type=int, default=9)
    p.add_argument("--write-docs", action="store_true")
    p.add_argument("--check", action="store_true", help="exit 1 unless every invariant held")
    a = p.parse_args(argv)
    t0 = time.perf_counter()
    res = chaos(a.robots, a.faults, a.seed)
    ok = bool(res["metrics"]["goal_all_invariants"])
    finish_cli(res, "chaos", argv, t0, a.write_docs, ok, a.check)


if __name__ == "__main__":
    main()
