"""Clocks for the fixed-rate loop and per-tick timing statistics.

- :class:`WallClock`: monotonic time; ``sleep_until`` sleeps to the deadline (the last
  ``spin`` seconds are busy-waited for a tighter edge). For the real rig.
- :class:`SimClock`: simulated time; ``sleep_until`` jumps to the deadline without sleeping, so
  the twin runs as fast as the CPU allows and compute time reads as 0 in its own time base.
- :class:`FakeClock` (tests): time advances only when told, so deadline misses can be scripted.

All times are seconds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol

import numpy as np

__all__ = ["Clock", "FakeClock", "SimClock", "TimingStats", "WallClock", "run_fixed_rate"]


class Clock(Protocol):
    """What the loop needs from a clock."""

    def now(self) -> float: ...

    def sleep_until(self, deadline: float) -> None: ...


class WallClock:
    """time.monotonic(); sleeps to each deadline, busy-waits the last ``spin`` seconds.

    The busy-wait costs CPU (0.2 ms of every 2 ms period: measured 7.0 % of a core at 500 Hz
    against 1.3 % without it), worth it on the rig's dedicated PC, not for a simulated robot."""

    HARDWARE_SPIN_S = 0.0002

    def __init__(self, spin: float = HARDWARE_SPIN_S) -> None:
        self.spin = spin

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, deadline: float) -> None:
        remaining = deadline - time.monotonic()
        if remaining > self.spin:
            time.sleep(remaining - self.spin)
        while time.monotonic() < deadline:
            pass


class SimClock:
    """Simulated time starting at ``t0``: never sleeps."""

    def __init__(self, t0: float = 0.0) -> None:
        self._t = t0

    def now(self) -> float:
        return self._t

    def sleep_until(self, deadline: float) -> None:
        if deadline > self._t:
            self._t = deadline


class FakeClock(SimClock):
    """A SimClock whose time can also be pushed by hand (``advance``) to fake compute time."""

    def advance(self, dt: float) -> None:
        self._t += dt


class TimingStats:
    """Per-tick compute time and period, in a ring buffer of the last ``capacity`` ticks.

    ``misses`` counts ticks that finished after the next tick's deadline (or started after
    their own deadline by more than one period); ``max_consecutive_misses`` the longest run.
    """

    def __init__(self, period: float, capacity: int = 8192) -> None:
        self.period = period
        self._compute = np.zeros(capacity)
        self._jitter = np.zeros(capacity)
        self._n = 0
        self.capacity = capacity
        self.ticks = 0
        self.misses = 0
        self.consecutive_misses = 0
        self.max_consecutive_misses = 0
        self.max_compute = 0.0

    def record(self, compute: float, period: float, missed: bool) -> None:
        """One tick: compute time (s), time since the previous tick's start (s), missed?"""
        i = self.ticks % self.capacity
        self._compute[i] = compute
        self._jitter[i] = period - self.period
        self.ticks += 1
        self._n = min(self._n + 1, self.capacity)
        if compute > self.max_compute:
            self.max_compute = compute
        if missed:
            self.misses += 1
            self.consecutive_misses += 1
            self.max_consecutive_misses = max(self.max_consecutive_misses, self.consecutive_misses)
        else:
            self.consecutive_misses = 0

    def summary(self) -> dict[str, float]:
        """compute_median_us / compute_p99_us / compute_max_us (window and all-time max),
        jitter_p99_us (|period - nominal|), ticks, misses."""
        n = self._n
        if n == 0:
            return {"ticks": 0.0, "misses": 0.0}
        c = self._compute[:n] * 1e6
        j = np.abs(self._jitter[:n]) * 1e6
        if self.ticks > 1 and n < self.capacity:
            j = j[1:]  # the first tick has no previous tick
        return {
            "ticks": float(self.ticks),
            "misses": float(self.misses),
            "max_consecutive_misses": float(self.max_consecutive_misses),
            "compute_median_us": float(np.median(c)),
            "compute_p99_us": float(np.percentile(c, 99)),
            "compute_max_us": self.max_compute * 1e6,
            "jitter_p99_us": float(np.percentile(j, 99)) if j.size else 0.0,
            "jitter_max_us": float(j.max()) if j.size else 0.0,
        }


def run_fixed_rate(
    clock: Clock,
    dt: float,
    body: Callable[[float, float, float], bool],
    stats: TimingStats,
    n_max: int | None = None,
    first: float | None = None,
) -> int:
    """Call ``body(start, period, last_compute)`` every ``dt`` s of ``clock`` time.

    Deadlines are ``t0 + k dt``. ``start`` is the clock time the tick began, ``period`` the time
    since the previous tick began, ``last_compute`` the previous tick's compute time (all in
    the clock's time base: 0 compute for a SimClock). A tick that ends after the next deadline
    is a miss; the schedule then skips to the next deadline in the future (no burst of
    catch-up ticks). Stops after ``n_max`` ticks or when ``body`` returns True. Returns the
    number of ticks run. ``first``: the first deadline (default: now).
    """
    deadline = clock.now() if first is None else first
    prev_start: float | None = None
    last_compute = 0.0
    k = 0
    while n_max is None or k < n_max:
        clock.sleep_until(deadline)
        start = clock.now()
        period = dt if prev_start is None else start - prev_start
        done = body(start, period, last_compute)
        end = clock.now()
        last_compute = end - start
        deadline += dt
        missed = end > deadline
        stats.record(last_compute, period, missed)
        if missed:
            deadline += dt * (int((end - deadline) / dt) + 1)
        prev_start = start
        k += 1
        if done:
            break
    return k
