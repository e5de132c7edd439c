"""Shared helpers for benchmarks: timing statistics and peers in their own virtualenvs.

Peers that cannot share our environment (pinned numpy, heavy trees) run in a venv of their own
under ``.venv-peers/<name>``, created on first use from PyPI, and are driven by a subprocess that
prints one JSON object.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PEER_ROOT = ROOT / ".venv-peers"


def stats_us(samples_ns: Sequence[int] | np.ndarray) -> dict[str, float]:
    """Median / p90 / p99 of per-call times given in ns, as microseconds."""
    a = np.asarray(samples_ns, dtype=np.float64) / 1e3
    return {
        "median_us": float(np.median(a)),
        "p90_us": float(np.percentile(a, 90)),
        "p99_us": float(np.percentile(a, 99)),
    }


def time_calls(fn: Callable[[Any], Any], inputs: Sequence[Any]) -> np.ndarray:
    """Time each call individually (perf_counter_ns); returns ns per call."""
    out = np.empty(len(inputs), dtype=np.int64)
    pc = time.perf_counter_ns
    for i, x in enumerate(inputs):
        t0 = pc()
        fn(x)
        out[i] = pc() - t0
    return out


def peer_python(name: str, requirements: Sequence[str]) -> Path:
    """Python of the peer venv ``name`` with ``requirements`` installed (created if missing)."""
    venv = PEER_ROOT / name
    py = venv / "bin" / "python"
    stamp = venv / ".requirements"
    want = "\n".join(requirements)
    if py.exists() and stamp.exists() and stamp.read_text() == want:
        return py
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run(
        [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check", *requirements],
        check=True,
    )
    stamp.write_text(want)
    return py


def run_peer(
    name: str, requirements: Sequence[str], script: Path, args: Sequence[str] = ()
) -> dict[str, Any]:
    """Run ``script`` with the peer venv's Python; it must print one JSON object last."""
    py = peer_python(name, requirements)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    proc = subprocess.run(
        [str(py), str(script), *args], capture_output=True, text=True, check=False, env=env
    )
    if proc.returncode != 0:
        raise RuntimeError(f"peer {name} failed: {proc.stderr.strip()[-2000:]}")
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def finish_cli(res: dict[str, Any], module: str, argv: Sequence[str] | None, t0: float,
               write_docs: bool, ok: bool, check: bool) -> None:
    """The end of a ``python -m benchmarks.<module>`` run: the command and wall time into the
    result, one JSON object on stdout, the docs block if asked, exit 1 if ``check`` and not
    ``ok``."""
    args = list(argv) if argv is not None else sys.argv[1:]
    res["command"] = f"python -m benchmarks.{module} " + " ".join(args)
    res["wall_s"] = round(time.perf_counter() - t0, 1)
    res.setdefault("peers", {})
    print(json.dumps(res))
    if write_docs:
        from benchmarks import registry

        registry.write_docs([res])
    if check and not ok:
        sys.exit(1)
