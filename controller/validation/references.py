"""Reference signals of the validation experiments, sampled at the loop rate.

A :class:`Reference` is the joint reference (q, qd, qdd) at every tick, plus the Cartesian
reference for the Cartesian experiments and the scoring windows. Steps are RAW steps (the
reference jumps, as in the paper's step tests); joint and Cartesian trajectories are smooth.

Every experiment begins with a ``settle`` period at its start pose (the plant is started
there; the controller pressurises the muscles and settles), which is never scored.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from controller.kinematics.planar import fk_batch, ik_batch
from controller.model.params import RobotModel

__all__ = [
    "Reference",
    "Window",
    "cartesian_reference",
    "circle_path",
    "hold_reference",
    "joint_track_reference",
    "line_path",
    "step_reference",
]

FloatArray = npt.NDArray[np.float64]
PathFn = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True, slots=True)
class Window:
    """A scored interval [t0, t1] s. For steps: joint index, start and target angle (rad)."""

    label: str
    t0: float
    t1: float
    joint: int = -1
    start: float = math.nan
    target: float = math.nan


@dataclass(frozen=True, slots=True)
class Reference:
    """t (N,) s; q, qd, qdd (N, 2) rad, rad/s, rad/s^2; p (N, 2) m or None."""

    name: str
    t: FloatArray
    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    p: FloatArray | None = None
    windows: tuple[Window, ...] = field(default_factory=tuple)

    @property
    def duration(self) -> float:
        return float(self.t[-1])


def _time(duration: float, rate_hz: float) -> FloatArray:
    n = round(duration * rate_hz) + 1
    return np.arange(n, dtype=np.float64) / rate_hz


def step_reference(
    q0: FloatArray,
    joint: int,
    amplitude: float,
    rate_hz: float,
    settle: float = 4.0,
    hold: float = 8.0,
    back: bool = True,
    name: str = "step",
) -> Reference:
    """Raw step of ``joint`` by ``amplitude`` rad from pose ``q0`` (2,) at t = settle, held for
    ``hold`` s; with ``back`` a step back to q0 follows, held as long."""
    t_end = settle + hold * (2 if back else 1)
    t = _time(t_end, rate_hz)
    q = np.tile(np.asarray(q0, dtype=np.float64), (t.size, 1))
    q1 = float(q0[joint] + amplitude)
    up = (t >= settle) & ((t < settle + hold) if back else True)
    q[up, joint] = q1
    wins = [Window(f"{name}_up", settle, settle + hold, joint, float(q0[joint]), q1)]
    if back:
        wins.append(Window(f"{name}_down", settle + hold, t_end, joint, q1, float(q0[joint])))
    z = np.zeros_like(q)
    return Reference(name, t, q, z, z.copy(), None, tuple(wins))


def hold_reference(
    q_start: FloatArray,
    poses: list[FloatArray],
    rate_hz: float,
    move: float = 3.0,
    hold: float = 6.0,
    settle: float = 4.0,
    name: str = "accuracy",
) -> Reference:
    """Visit ``poses`` one after the other with smooth (minimum-jerk) joint moves of ``move`` s,
    holding each for ``hold`` s; one window per pose covering its hold."""
    segs: list[tuple[FloatArray, FloatArray, float]] = []
    cur = np.asarray(q_start, dtype=np.float64)
    segs.append((cur, cur, settle))
    for p in poses:
        pn = np.asarray(p, dtype=np.float64)
        segs.append((cur, pn, move))
        segs.append((pn, pn, hold))
        cur = pn
    total = sum(s[2] for s in segs)
    t = _time(total, rate_hz)
    q = np.empty((t.size, 2))
    qd = np.zeros((t.size, 2))
    qdd = np.zeros((t.size, 2))
    wins: list[Window] = []
    t0 = 0.0
    for i, (a, b, d) in enumerate(segs):
        m = (t >= t0 - 1e-12) & (t <= t0 + d + 1e-12)
        s, sd, sdd = _min_jerk((t[m] - t0) / d)
        q[m] = a + np.outer(s, b - a)
        qd[m] = np.outer(sd / d, b - a)
        qdd[m] = np.outer(sdd / d**2, b - a)
        if i > 0 and i % 2 == 0:
            wins.append(Window(f"{name}_{len(wins)}", t0, t0 + d, -1, math.nan, math.nan))
        t0 += d
    return Reference(name, t, q, qd, qdd, None, tuple(wins))


def _min_jerk(x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    x = np.clip(x, 0.0, 1.0)
    s = x**3 * (10 - 15 * x + 6 * x * x)
    sd = 30 * x * x * (1 - x) ** 2
    sdd = 60 * x * (1 - x) * (1 - 2 * x)
    return s, sd, sdd


def joint_track_reference(
    q0: FloatArray,
    joint: int,
    amplitude: float,
    period: float,
    cycles: int,
    rate_hz: float,
    settle: float = 4.0,
    name: str = "track",
) -> Reference:
    """Raised-cosine excursion of ``joint``: q = q0 + A (1 - cos(2 pi t / T)) / 2 for
    ``cycles`` periods after ``settle`` s (starts and ends at rest, smooth)."""
    t = _time(settle + cycles * period, rate_hz)
    tau = np.clip(t - settle, 0.0, None)
    w = 2.0 * math.pi / period
    q = np.tile(np.asarray(q0, dtype=np.float64), (t.size, 1))
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    act = t >= settle
    q[act, joint] += amplitude * (1.0 - np.cos(w * tau[act])) / 2.0
    qd[act, joint] = amplitude * w * np.sin(w * tau[act]) / 2.0
    qdd[act, joint] = amplitude * w * w * np.cos(w * tau[act]) / 2.0
    win = Window(name, settle, float(t[-1]), joint)
    return Reference(name, t, q, qd, qdd, None, (win,))


def line_path(start: FloatArray, end: FloatArray) -> tuple[float, PathFn]:
    """Straight line: (length m, p(s) for arc length s in m)."""
    a = np.asarray(start, dtype=np.float64)
    b = np.asarray(end, dtype=np.float64)
    length = float(np.linalg.norm(b - a))
    u = (b - a) / length

    def p(s: FloatArray) -> FloatArray:
        return a + np.outer(s, u)

    return length, p


def circle_path(
    centre: FloatArray, radius: float, start_angle: float = 0.0
) -> tuple[float, PathFn]:
    """Full counter-clockwise circle: (circumference m, p(s))."""
    c = np.asarray(centre, dtype=np.float64)

    def p(s: FloatArray) -> FloatArray:
        a = start_angle + s / radius
        return c + radius * np.stack((np.cos(a), np.sin(a)), axis=-1)

    return 2.0 * math.pi * radius, p


def cartesian_reference(
    model: RobotModel,
    length: float,
    path: PathFn,
    speed: float,
    accel: float,
    rate_hz: float,
    settle: float = 4.0,
    back: bool = False,
    name: str = "cartesian",
) -> Reference:
    """Hand path ``path`` (p(s), s in [0, length] m) at a trapezoidal speed profile with
    cosine-smoothed (jerk-bounded) ramps: peak ``speed`` m/s, ramp time speed / accel s.
    With ``back`` the path is retraced back to the start. Joint reference by IK (the
    elbow branch inside the limits); rates and accelerations by finite differences."""
    t_ramp = speed / accel
    t_move = length / speed + t_ramp
    legs = 2 if back else 1
    t = _time(settle + legs * t_move, rate_hz)
    s = np.zeros(t.size)
    for leg in range(legs):
        tau = np.clip(t - settle - leg * t_move, 0.0, t_move)
        sl = _trapezoid(tau, length, speed, t_ramp)
        if leg == 0:
            s = sl
        else:
            act = t >= settle + leg * t_move
            s[act] = length - sl[act]
    p = np.asarray(path(s), dtype=np.float64)
    ikr = ik_batch(p, model)
    q = np.asarray(ikr.q, dtype=np.float64)
    if not bool(np.all(ikr.ok)):
        bad = int(np.argmin(ikr.ok))
        raise ValueError(f"{name}: path point {p[bad]} m is not reachable inside the joint limits")
    dt = 1.0 / rate_hz
    qd = np.gradient(q, dt, axis=0)
    qdd = np.gradient(qd, dt, axis=0)
    win = Window(name, settle, float(t[-1]))
    # keep FK-consistent reference positions
    p = fk_batch(q, model.l1, model.l2)
    return Reference(name, t, q, qd, qdd, p, (win,))


def _trapezoid(tau: FloatArray, length: float, v: float, t_ramp: float) -> FloatArray:
    """Arc length at time tau of a move with raised-cosine speed ramps of t_ramp s to speed v;
    total time length / v + t_ramp."""
    t_tot = length / v + t_ramp
    out = np.empty_like(tau)
    for i, x in enumerate(tau):
        if x <= t_ramp:
            out[i] = v * (x / 2.0 - t_ramp / (2.0 * math.pi) * math.sin(math.pi * x / t_ramp))
        elif x <= t_tot - t_ramp:
            out[i] = v * t_ramp / 2.0 + v * (x - t_ramp)
        else:
            y = t_tot - x
            out[i] = length - v * (
                y / 2.0 - t_ramp / (2.0 * math.pi) * math.sin(math.pi * y / t_ramp)
            )
    return np.clip(out, 0.0, length)
