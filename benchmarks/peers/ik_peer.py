"""IK peers for benchmarks/ik.py: roboticstoolbox-python ik_LM (C++) and ikpy, same targets.

Self-contained (runs in the peer venv .venv-peers/ik, without our package): reads the targets
(N, 2) m from a .npy file, solves each one individually timed (perf_counter_ns, gc on, after a
short warm-up) and prints ONE JSON object {peer label: metrics} as its last line.

Success criterion, the same as ours: |FK(q) - target| < --threshold m (FK computed here with
numpy, not by the library) and q within the joint limits (1e-9 rad tolerance) after wrapping
angles to [-pi, pi) (a returned q1 + 2 pi is the same pose and a controller would wrap it).

    python ik_peer.py --targets t.npy --l1 0.435 --l2 0.385 \
        --qlim -1.9199 1.5708 0 2.7925 --peers rtb_default,rtb_tight,ikpy_default,ikpy_mid
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

LIMIT_EPS = 1e-9

LABELS = {
    "rtb_default": "roboticstoolbox-python ik_LM (C++), default tol=1e-6",
    "rtb_tight": "roboticstoolbox-python ik_LM (C++), tol=1e-14",
    "ikpy_default": "ikpy inverse_kinematics, default initial guess",
    "ikpy_mid": "ikpy inverse_kinematics, mid-range initial guess",
}


def _fk(q: np.ndarray, l1: float, l2: float) -> np.ndarray:
    a = q[:, 0] + q[:, 1]
    return np.column_stack(
        (l1 * np.cos(q[:, 0]) + l2 * np.cos(a), l1 * np.sin(q[:, 0]) + l2 * np.sin(a))
    )


def _measure(
    solve: Callable[[int], tuple[np.ndarray, bool | None]],
    n: int,
    targets: np.ndarray,
    l1: float,
    l2: float,
    qlim: np.ndarray,
    threshold: float,
) -> dict[str, Any]:
    for i in range(min(20, n)):  # warm-up (imports, caches)
        solve(i)
    pc = time.perf_counter_ns
    ns = np.empty(n, dtype=np.int64)
    qs = np.empty((n, 2))
    flags: list[bool] = []
    for i in range(n):
        t0 = pc()
        q, flag = solve(i)
        ns[i] = pc() - t0
        qs[i] = q
        if flag is not None:
            flags.append(bool(flag))
    qw = np.mod(qs + math.pi, 2 * math.pi) - math.pi
    err = np.linalg.norm(_fk(qw, l1, l2) - targets[:n], axis=1)
    within = np.all((qw >= qlim[:, 0] - LIMIT_EPS) & (qw <= qlim[:, 1] + LIMIT_EPS), axis=1)
    ok = within & (err < threshold)
    us = ns / 1e3
    out: dict[str, Any] = {
        "scalar_us": float(np.median(us)),
        "p90_us": float(np.percentile(us, 90)),
        "success_rate": float(ok.mean()),
        "success_rate_1um": float((within & (err < 1e-6)).mean()),
        "within_limits_rate": float(within.mean()),
        "median_err_m": float(np.median(err)),
        "max_err_m": float(err.max()),
        "n": n,
    }
    if flags:
        out["library_success_rate"] = float(np.mean(flags))
    return out


def _rtb(
    targets: np.ndarray, l1: float, l2: float, qlim: np.ndarray, tol: float | None
) -> tuple[Callable[[int], tuple[np.ndarray, bool | None]], str]:
    import roboticstoolbox as rtb

    ets = (
        rtb.ET.Rz(qlim=list(qlim[0]))
        * rtb.ET.tx(l1)
        * rtb.ET.Rz(qlim=list(qlim[1]))
        * rtb.ET.tx(l2)
    )
    robot = rtb.ERobot(ets)
    mask = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    poses = []
    for x, y in targets:
        t = np.eye(4)
        t[0, 3], t[1, 3] = x, y
        poses.append(t)
    kw: dict[str, Any] = {"mask": mask}
    if tol is not None:
        kw["tol"] = tol

    def solve(i: int) -> tuple[np.ndarray, bool | None]:
        sol = robot.ik_LM(poses[i], **kw)
        return np.asarray(sol.q, dtype=float), bool(sol.success)

    return solve, f"roboticstoolbox-python {rtb.__version__}"


def _ikpy(
    targets: np.ndarray, l1: float, l2: float, qlim: np.ndarray, mid: bool
) -> tuple[Callable[[int], tuple[np.ndarray, bool | None]], str]:
    import ikpy
    from ikpy.chain import Chain
    from ikpy.link import OriginLink, URDFLink

    zero = np.zeros(3)
    chain = Chain(
        name="pneumarm",
        links=[
            OriginLink(),
            URDFLink("shoulder", zero, zero, rotation=np.array([0, 0, 1.0]), bounds=tuple(qlim[0])),
            URDFLink(
                "elbow",
                np.array([l1, 0, 0.0]),
                zero,
                rotation=np.array([0, 0, 1.0]),
                bounds=tuple(qlim[1]),
            ),
            URDFLink("handle", np.array([l2, 0, 0.0]), zero, joint_type="fixed"),
        ],
        active_links_mask=[False, True, True, False],
    )
    pts = [np.array([x, y, 0.0]) for x, y in targets]
    init = None
    if mid:
        init = np.array([0.0, qlim[0].mean(), qlim[1].mean(), 0.0])

    def solve(i: int) -> tuple[np.ndarray, bool | None]:
        if init is None:
            full = chain.inverse_kinematics(target_position=pts[i])
        else:
            full = chain.inverse_kinematics(target_position=pts[i], initial_position=init)
        return np.asarray(full[1:3], dtype=float), None

    return solve, f"ikpy {getattr(ikpy, '__version__', '?')}"


def run(
    targets: np.ndarray,
    l1: float,
    l2: float,
    qlim: np.ndarray,
    peers: list[str],
    threshold: float = 1e-9,
) -> dict[str, dict[str, Any]]:
    """Metrics per peer label for the given targets (N, 2) m."""
    out: dict[str, dict[str, Any]] = {}
    n = len(targets)
    for key in peers:
        if key == "rtb_default":
            solve, version = _rtb(targets, l1, l2, qlim, None)
        elif key == "rtb_tight":
            solve, version = _rtb(targets, l1, l2, qlim, 1e-14)
        elif key == "ikpy_default":
            solve, version = _ikpy(targets, l1, l2, qlim, mid=False)
        elif key == "ikpy_mid":
            solve, version = _ikpy(targets, l1, l2, qlim, mid=True)
        else:
            raise SystemExit(f"unknown peer {key!r}; known: {', '.join(LABELS)}")
        metrics = _measure(solve, n, targets, l1, l2, qlim, threshold)
        metrics["library"] = version
        out[LABELS[key]] = metrics
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--targets", required=True, help=".npy file, (N, 2) m")
    ap.add_argument("--l1", type=float, required=True)
    ap.add_argument("--l2", type=float, required=True)
    ap.add_argument("--qlim", type=float, nargs=4, required=True, help="q1lo q1hi q2lo q2hi rad")
    ap.add_argument("--peers", default="rtb_default,rtb_tight,ikpy_default,ikpy_mid")
    ap.add_argument("--threshold", type=float, default=1e-9, help="success threshold, m")
    a = ap.parse_args()
    targets = np.load(a.targets)
    qlim = np.array(a.qlim, dtype=float).reshape(2, 2)
    res = run(targets, a.l1, a.l2, qlim, a.peers.split(","), a.threshold)
    print(json.dumps(res))


if __name__ == "__main__":
    main()
