"""IK: closed-form scalar and vectorised solves vs roboticstoolbox ik_LM and ikpy, same targets.

Targets: FK(q) for q uniform in the joint rectangle (fixed seed), so every target is reachable
within the limits. Success = |FK(q) - target| < 1e-9 m and q within the limits, for us and for
every peer alike. Full mode: 1000 scalar targets, 1,000,000 vector points, peers
roboticstoolbox-python 1.5.0 (C++ ik_LM, default tol and tol=1e-14) and ikpy 4.2.1 (default and
mid-range initial guess) in their own venv. Quick mode (tests): 100 targets, 10,000 vector
points, only the ikpy peers from our own environment.
"""

from __future__ import annotations

import gc
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import ROOT, run_peer, time_calls
from controller.kinematics import fk_batch, ik, ik_batch
from controller.model import RobotModel, default_robot

NAME = "ik"
SEED = 20220377  # Bioengineering 2022, 9, 377
THRESHOLD = 1e-9  # m
PEER_SCRIPT = ROOT / "benchmarks" / "peers" / "ik_peer.py"
PEER_REQUIREMENTS = ["roboticstoolbox-python==1.5.0", "ikpy==4.2.1"]
FULL_PEERS = "rtb_default,rtb_tight,ikpy_default,ikpy_mid"
QUICK_PEERS = "ikpy_default,ikpy_mid"


def _uniform_q(model: RobotModel, n: int, rng: np.random.Generator) -> np.ndarray:
    return np.column_stack(
        (
            rng.uniform(model.shoulder.lower, model.shoulder.upper, n),
            rng.uniform(model.elbow.lower, model.elbow.upper, n),
        )
    )


def _success(
    q: np.ndarray, targets: np.ndarray, model: RobotModel, threshold: float = THRESHOLD
) -> tuple[np.ndarray, np.ndarray]:
    err = np.linalg.norm(fk_batch(q, model.l1, model.l2) - targets, axis=1)
    within = np.all((q >= model.q_min) & (q <= model.q_max), axis=1)
    return within & (err < threshold), err


def _ours_scalar(targets: np.ndarray, model: RobotModel) -> dict[str, Any]:
    pts = [(float(x), float(y)) for x, y in targets]

    def solve(p: tuple[float, float]) -> tuple[float, float]:
        return ik(p[0], p[1], model)

    for p in pts[:20]:
        solve(p)
    ns = time_calls(solve, pts)
    q = np.array([solve(p) for p in pts])
    ok, err = _success(q, targets, model)
    ok_1um, _ = _success(q, targets, model, 1e-6)
    us = ns / 1e3
    return {
        "scalar_us": float(np.median(us)),
        "scalar_p90_us": float(np.percentile(us, 90)),
        "success_rate": float(ok.mean()),
        "success_rate_1um": float(ok_1um.mean()),
        "max_err_m": float(err.max()),
    }


def _ours_vector(model: RobotModel, n: int, reps: int, rng: np.random.Generator) -> dict[str, Any]:
    q0 = _uniform_q(model, n, rng)
    p = fk_batch(q0, model.l1, model.l2)
    ik_batch(p[:1000], model)  # warm-up
    times = []
    res = None
    for _ in range(reps):
        gc.collect()
        t0 = time.perf_counter_ns()
        res = ik_batch(p, model)
        times.append(time.perf_counter_ns() - t0)
    assert res is not None
    ok, err = _success(res.q, p, model)
    best, med = min(times) / n, float(np.median(times)) / n
    return {
        "vector_ns_per_point": best,
        "vector_ns_per_point_median": med,
        "vector_points": n,
        "vector_reps": reps,
        "vector_success_rate": float(ok.mean()),
        "vector_max_err_m": float(err.max()),
        "vector_max_joint_err_rad": float(np.nanmax(np.abs(res.q - q0))),
    }


def _peers(targets: np.ndarray, model: RobotModel, quick: bool) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "targets.npy"
        np.save(path, targets)
        lo, hi = model.q_min, model.q_max
        args = [
            "--targets",
            str(path),
            "--l1",
            repr(model.l1),
            "--l2",
            repr(model.l2),
            "--qlim",  # q1lo q1hi q2lo q2hi, rad
            *(repr(float(v)) for v in (lo[0], hi[0], lo[1], hi[1])),
            "--threshold",
            repr(THRESHOLD),
        ]
        if quick:
            # ikpy is in our dev extra: no peer venv needed for `make test`.
            proc = subprocess.run(
                [sys.executable, str(PEER_SCRIPT), *args, "--peers", QUICK_PEERS],
                capture_output=True,
                text=True,
                check=False,
            )
            if proc.returncode != 0:
                raise RuntimeError(f"ikpy peer failed: {proc.stderr.strip()[-2000:]}")
            out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
            return out
        return run_peer(NAME, PEER_REQUIREMENTS, PEER_SCRIPT, [*args, "--peers", FULL_PEERS])


def run(quick: bool = False) -> dict[str, Any]:
    model = default_robot()
    rng = np.random.default_rng(SEED)
    n_scalar = 100 if quick else 1000
    n_vector = 10_000 if quick else 1_000_000
    targets = fk_batch(_uniform_q(model, n_scalar, rng), model.l1, model.l2)

    metrics: dict[str, Any] = {"targets": n_scalar}
    metrics.update(_ours_scalar(targets, model))
    metrics.update(_ours_vector(model, n_vector, 3 if quick else 7, rng))
    peers = _peers(targets, model, quick)
    # Ours again after the peers, so both sides see a similar machine state; report the better.
    again = _ours_scalar(targets, model)
    metrics["scalar_us_after_peers"] = again["scalar_us"]

    fastest = min(peers.items(), key=lambda kv: kv[1]["scalar_us"])
    ours = max(metrics["scalar_us"], again["scalar_us"])  # the less favourable of our two runs
    metrics["speedup_vs_fastest_peer"] = fastest[1]["scalar_us"] / ours
    for key, name in (("success_rate", "exact"), ("success_rate_1um", "exact_1um")):
        exact = [v["scalar_us"] for v in peers.values() if v[key] == 1.0]
        if exact:  # fastest peer that is 100 % successful at 1e-9 m (resp. 1e-6 m)
            metrics[f"speedup_vs_fastest_{name}_peer"] = min(exact) / ours
    notes = [
        f"Targets: FK(q), q uniform in the joint rectangle (seed {SEED}); success = |FK(q) -"
        f" target| < {THRESHOLD:g} m and q within limits (peers' angles wrapped to [-pi, pi)).",
        "scalar_us = median of individually timed solves (perf_counter_ns, gc on, ~60 ns timer"
        " overhead included) on the same targets as the peers; vector_ns_per_point = best of"
        " the reps of ik_batch (median also given).",
        f"speedup_vs_fastest_peer = fastest peer's scalar_us ({fastest[0]}) / the slower of our"
        " two scalar runs (before and after the peers).",
        "rtb's tol bounds E = 0.5 e^T W e, so the default 1e-6 allows |e| up to about 1.4e-3 m:"
        " its own success flag says ~100 % while few solves are within 1e-9 m; tol=1e-14 is"
        " the fairer comparison. success_rate_1um is the same criterion at 1e-6 m, for"
        " comparison with /work/shared/reference/peers.md section 6.",
        "speedup_vs_fastest_exact_peer / speedup_vs_fastest_exact_1um_peer compare with the"
        " fastest peer that solved every target to 1e-9 m / 1e-6 m; absent when no peer did.",
    ]
    if quick:
        notes.append("Quick mode: 100 targets, 10,000 vector points, ikpy peers only.")
    return {"name": NAME, "metrics": metrics, "peers": peers, "notes": notes}
