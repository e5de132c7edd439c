"""The safety rules, one small named function each: ``rule(ctx, cfg, limits, mem) -> Breach |
None``. Thresholds and rationale: docs/safety.md. Per-tick arithmetic on Python floats; the
two-operand ``max`` is written as a conditional (``b if b > a else a``, which is what the
builtin computes, NaN included) because the builtin's call costs ~0.15 us."""

from __future__ import annotations

import math
from collections.abc import Callable

from controller.model import units
from controller.runtime.safety_types import (
    Breach,
    SafetyConfig,
    SafetyContext,
    SafetyLimits,
    SafetyMemory,
    Severity,
)

__all__ = ["RULES", "Rule"]


Rule = Callable[[SafetyContext, SafetyConfig, SafetyLimits, SafetyMemory], Breach | None]


def _ema_gain(dt: float, tau: float) -> float:
    """Gain of a first-order filter with time constant tau sampled every dt (1 if tau = 0)."""
    return 1.0 if tau <= 0.0 else dt / (tau + dt)


def _dwell(since: float | None, cond: bool, t: float) -> float | None:
    """Start / keep / clear a dwell timer."""
    if not cond:
        return None
    return t if since is None else since


# ---------------------------------------------------------------- position and speed limits


def machine_limit(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """Measured angle beyond a machine limit by more than the tolerance: stop (high).
    Within the warn margin inside a limit: warn (low)."""
    worst: Breach | None = None
    for j in (0, 1):
        q = c.q[j]  # NaN compares False: handled by sensor_nonfinite
        lo, hi = L.q_min[j] - q, q - L.q_max[j]
        over = hi if hi > lo else lo  # = max(lo, hi), NaN included, without the call
        if over > k.machine_stop_tolerance:
            return Breach(
                "machine_limit",
                f"joint {j} beyond the machine limit by {units.to_deg(over):.1f} deg",
                over,
                k.machine_stop_tolerance,
                Severity.HIGH,
            )
        if over > -k.machine_warn_margin and worst is None:
            worst = Breach(
                "machine_limit",
                f"joint {j} within {units.to_deg(k.machine_warn_margin):.0f}"
                " deg of the machine limit",
                over,
                -k.machine_warn_margin,
                Severity.LOW,
            )
    return worst


def patient_rom(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """Measured angle outside the patient's range of motion: warn up to the stop margin,
    stop (high) beyond it."""
    worst: Breach | None = None
    for j in (0, 1):
        q = c.q[j]
        lo, hi = L.rom_min[j] - q, q - L.rom_max[j]
        over = hi if hi > lo else lo  # = max(lo, hi)
        if over > k.rom_stop_margin:
            return Breach(
                "patient_rom",
                f"joint {j} outside the patient's ROM by {units.to_deg(over):.1f} deg",
                over,
                k.rom_stop_margin,
                Severity.HIGH,
            )
        if over > 0.0 and worst is None:
            worst = Breach(
                "patient_rom",
                f"joint {j} outside the patient's ROM (warn band)",
                over,
                0.0,
                Severity.LOW,
            )
    return worst


def joint_speed(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """Smoothed joint speed above the cap: warn; above cap x stop factor for the dwell: stop.

    The speed is the estimate's |qd| through a first-order filter of ``speed_filter_time``: the
    12-bit potentiometer leaves several deg/s of noise on the estimate, which alone would trip
    a tight threshold; the filter reads a real overspeed within a fraction of its time."""
    a = _ema_gain(c.dt, k.speed_filter_time)
    f = m.qd_abs
    f[0] += a * (abs(c.qdh[0]) - f[0])
    f[1] += a * (abs(c.qdh[1]) - f[1])
    v = f[0] if f[0] > f[1] else f[1]
    if v != v:  # NaN estimate: restart the filter (sensor rules report the cause)
        f[0] = f[1] = 0.0
    cap = L.max_joint_speed
    m.speed_since = _dwell(m.speed_since, v > cap * k.speed_stop_factor, c.t)
    if m.speed_since is not None and c.t - m.speed_since >= k.speed_dwell:
        return Breach(
            "joint_speed",
            f"joint speed {units.to_deg(v):.0f} deg/s above {k.speed_stop_factor:g} x the cap",
            v,
            cap * k.speed_stop_factor,
            Severity.HIGH,
        )
    if v > cap:
        return Breach("joint_speed", "joint speed above the cap (warn)", v, cap, Severity.LOW)
    return None


def ee_speed(c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory) -> Breach | None:
    """Smoothed end-effector speed |J(q) qd| above the cap: warn; above cap x factor for the
    dwell: stop (filtered like :func:`joint_speed`)."""
    q1, q2 = c.qh
    w1, w2 = c.qdh
    a = q1 + q2
    s1, c1, sa, ca = math.sin(q1), math.cos(q1), math.sin(a), math.cos(a)
    wa = w1 + w2
    vx = -L.l1 * s1 * w1 - L.l2 * sa * wa
    vy = L.l1 * c1 * w1 + L.l2 * ca * wa
    m.ee_f += _ema_gain(c.dt, k.speed_filter_time) * (math.hypot(vx, vy) - m.ee_f)
    v = m.ee_f
    if v != v:
        m.ee_f = 0.0
    cap = L.max_ee_speed
    m.ee_since = _dwell(m.ee_since, v > cap * k.speed_stop_factor, c.t)
    if m.ee_since is not None and c.t - m.ee_since >= k.speed_dwell:
        return Breach(
            "ee_speed",
            f"hand speed {units.to_mm(v):.0f} mm/s above {k.speed_stop_factor:g} x the cap",
            v,
            cap * k.speed_stop_factor,
            Severity.HIGH,
        )
    if v > cap:
        return Breach("ee_speed", "hand speed above the cap (warn)", v, cap, Severity.LOW)
    return None


def tracking_error(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """|q_ref - q| above the bound on either joint for longer than the dwell: stop (medium)."""
    if not c.motion or c.q_ref is None:
        m.track_since = None
        return None
    e0, e1 = abs(c.q_ref[0] - c.qh[0]), abs(c.q_ref[1] - c.qh[1])
    e = e1 if e1 > e0 else e0  # = max(e0, e1)
    m.track_since = _dwell(m.track_since, e > k.tracking_error_bound, c.t)
    if m.track_since is not None and c.t - m.track_since >= k.tracking_dwell:
        return Breach(
            "tracking_error",
            f"tracking error {units.to_deg(e):.1f} deg for {c.t - m.track_since:.2f} s",
            e,
            k.tracking_error_bound,
            Severity.MEDIUM,
        )
    return None


# ---------------------------------------------------------------- pressure


def pressure_limit(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """A couple's pressure above the cap + tolerance: stop (high). Near the cap the supply valve
    of that couple is blocked (the written duty is changed) and a low breach reports it."""
    p = c.pressure
    if p is None:
        return None
    pmax = p[0]  # = max(p), without the call
    for x in p:
        if x > pmax:
            pmax = x
    if pmax > L.max_pressure + k.pressure_tolerance:
        return Breach(
            "pressure_limit",
            f"couple pressure {units.to_mpa(pmax):.3f} MPa above the cap",
            pmax,
            L.max_pressure + k.pressure_tolerance,
            Severity.HIGH,
        )
    blocked: Breach | None = None
    near = L.max_pressure - k.pressure_near_cap
    duty = c.duty
    for i in range(4):
        if p[i] >= near and duty[2 * i] > 0.0:
            duty[2 * i] = 0.0
            blocked = Breach(
                "pressure_limit",
                f"couple {i} near the pressure cap: supply blocked",
                p[i],
                near,
                Severity.LOW,
            )
    return blocked


def supply_pressure(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """Supply above the cap + tolerance (regulator failure): high. Below supply_min (supply
    loss, the arm cannot be driven): medium."""
    s = c.supply
    if s is None or not math.isfinite(s):
        return None
    if s > L.max_pressure + k.pressure_tolerance:
        return Breach(
            "supply_pressure",
            f"supply {units.to_mpa(s):.3f} MPa above the cap",
            s,
            L.max_pressure + k.pressure_tolerance,
            Severity.HIGH,
        )
    if s < k.supply_min:
        return Breach(
            "supply_pressure",
            f"supply {units.to_mpa(s):.3f} MPa: supply loss",
            s,
            k.supply_min,
            Severity.MEDIUM,
        )
    return None


# ---------------------------------------------------------------- sensor plausibility


def sensor_nonfinite(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """A NaN or infinite angle, voltage, couple pressure or supply pressure: stop (high)."""
    # one sum is cheaper than 8-11 isfinite calls; NaN / inf propagate through it
    total = c.q[0] + c.q[1] + c.volts[0] + c.volts[1]
    if c.pressure is not None:
        total += c.pressure[0] + c.pressure[1] + c.pressure[2] + c.pressure[3]
    if c.supply is not None:
        total += c.supply
    if math.isfinite(total):
        return None
    vals = (*c.q, *c.volts, *(c.pressure or ()), *(() if c.supply is None else (c.supply,)))
    bad = next((v for v in vals if not math.isfinite(v)), total)
    return Breach("sensor_nonfinite", "non-finite sensor value", bad, 0.0, Severity.HIGH)


def sensor_range(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """Potentiometer voltage outside [volts_min, volts_max]: open circuit or short (high)."""
    for j in (0, 1):
        v = c.volts[j]
        if v < k.volts_min or v > k.volts_max:
            lim = k.volts_min if v < k.volts_min else k.volts_max
            return Breach(
                "sensor_range",
                f"potentiometer {j} at {v:.2f} V: open circuit or short",
                v,
                lim,
                Severity.HIGH,
            )
    return None


def sensor_jump(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """A step in a measured angle beyond what the arm can physically do in one tick, CONFIRMED on
    the next tick: high. A one-sample spike that comes straight back is an ADC noise outlier (a
    12-bit DAQ with 2 LSB RMS noise gives several per minute at 500 Hz: seen on the twin), not a
    jump; a step that persists (slipping shaft, broken track, bad wiring) is. Steps larger than
    ``jump_immediate`` trip at once. Latency of a confirmed jump: one tick."""
    prev = m.prev_q
    q = c.q
    finite = math.isfinite(q[0]) and math.isfinite(q[1])
    m.prev_q = q if finite else prev
    if prev is None or not finite:
        return None
    lim = k.jump_floor + k.jump_speed * c.dt
    ref = m.jump_ref
    if ref is not None:
        m.jump_ref = None
        a0, a1 = abs(q[0] - ref[0]), abs(q[1] - ref[1])
        d2 = a1 if a1 > a0 else a0  # = max(a0, a1)
        if d2 > lim:
            return Breach(
                "sensor_jump",
                f"angle jumped {units.to_deg(d2):.1f} deg and stayed there",
                d2,
                lim,
                Severity.HIGH,
            )
        return None  # the spike came back: noise
    a0, a1 = abs(q[0] - prev[0]), abs(q[1] - prev[1])
    d = a1 if a1 > a0 else a0  # = max(a0, a1)
    if d > k.jump_immediate:
        return Breach(
            "sensor_jump",
            f"angle jumped {units.to_deg(d):.1f} deg in one tick",
            d,
            k.jump_immediate,
            Severity.HIGH,
        )
    if d > lim:
        m.jump_ref = prev
    return None


def sensor_stale(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """The sample time did not advance, or lags the loop, for longer than stale_timeout: high."""
    if m.prev_reading_t is None or c.reading_t > m.prev_reading_t:
        m.fresh_t = c.t
    m.prev_reading_t = c.reading_t
    fresh = c.t if m.fresh_t is None else m.fresh_t
    a0, a1 = c.t - fresh, c.t - c.reading_t
    age = a1 if a1 > a0 else a0  # = max(a0, a1)
    if not math.isfinite(age) or age > k.stale_timeout:
        return Breach(
            "sensor_stale",
            f"no fresh sensor sample for {age * 1e3:.0f} ms",
            age,
            k.stale_timeout,
            Severity.HIGH,
        )
    return None


# ---------------------------------------------------------------- actuator plausibility


def valve_response(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """Supply commanded >= response_duty for response_time but the couple pressure rose less
    than response_min_rise (stuck valve or supply loss): medium. Needs pressure sensors."""
    p = c.pressure
    if p is None or not c.motion:
        m.supply_since = [None] * 4
        return None
    near = L.max_pressure - k.pressure_near_cap - k.response_min_rise
    for i in range(4):
        cond = c.duty[2 * i] >= k.response_duty and p[i] < near
        since = m.supply_since[i]
        if not cond:
            m.supply_since[i] = None
            continue
        if since is None:
            m.supply_since[i] = c.t
            m.supply_p0[i] = p[i]
            continue
        if c.t - since >= k.response_time:
            rise = p[i] - m.supply_p0[i]
            if rise < k.response_min_rise:
                return Breach(
                    "valve_response",
                    f"couple {i} supplied for {c.t - since:.2f} s but"
                    f" pressure rose {units.to_kpa(rise):.1f} kPa",
                    rise,
                    k.response_min_rise,
                    Severity.MEDIUM,
                )
            m.supply_since[i] = c.t  # passed: start a new window
            m.supply_p0[i] = p[i]
    return None


def reverse_motion(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """The joint moves against a strong command for longer than reverse_time (stuck valve,
    swapped tubes, supply loss, or the patient fighting the robot): high."""
    u = c.u
    if u is None or not c.motion:
        m.reverse_since = [None, None]
        return None
    for j in (0, 1):
        net = 0.5 * (u[2 * j] - u[2 * j + 1])
        against = (
            abs(net) >= k.reverse_command and c.qdh[j] * math.copysign(1.0, net) < -k.reverse_speed
        )
        m.reverse_since[j] = _dwell(m.reverse_since[j], against, c.t)
        since = m.reverse_since[j]
        if since is not None and c.t - since >= k.reverse_time:
            return Breach(
                "reverse_motion",
                f"joint {j} moves against its command for {c.t - since:.2f} s",
                c.qdh[j],
                k.reverse_speed,
                Severity.HIGH,
            )
    return None


# ---------------------------------------------------------------- loop and link


def loop_overrun(
    c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory
) -> Breach | None:
    """Compute time beyond compute_budget x period, or a period beyond (1 + period_tolerance) x
    nominal, on overrun_count consecutive ticks: medium."""
    over = c.compute_s > k.compute_budget * c.dt or c.period_s > (1.0 + k.period_tolerance) * c.dt
    m.overruns = m.overruns + 1 if over else 0
    if m.overruns >= k.overrun_count:
        return Breach(
            "loop_overrun",
            f"{m.overruns} consecutive loop overruns",
            m.overruns,
            k.overrun_count,
            Severity.MEDIUM,
        )
    return None


def heartbeat(c: SafetyContext, k: SafetyConfig, L: SafetyLimits, m: SafetyMemory) -> Breach | None:
    """No heartbeat from the link for longer than heartbeat_timeout: medium (lost link)."""
    if k.heartbeat_timeout is None:
        return None
    hb = c.last_heartbeat
    age = math.inf if hb is None else c.t - hb
    if age > k.heartbeat_timeout:
        return Breach(
            "heartbeat",
            "no heartbeat from the link" if hb is None else f"no heartbeat for {age * 1e3:.0f} ms",
            age,
            k.heartbeat_timeout,
            Severity.MEDIUM,
        )
    return None


#: Every rule, in evaluation order. The bit of a rule in the telemetry flags is its index.
RULES: tuple[tuple[str, Rule], ...] = (
    ("sensor_nonfinite", sensor_nonfinite),
    ("sensor_range", sensor_range),
    ("sensor_jump", sensor_jump),
    ("sensor_stale", sensor_stale),
    ("machine_limit", machine_limit),
    ("patient_rom", patient_rom),
    ("joint_speed", joint_speed),
    ("ee_speed", ee_speed),
    ("tracking_error", tracking_error),
    ("pressure_limit", pressure_limit),
    ("supply_pressure", supply_pressure),
    ("valve_response", valve_response),
    ("reverse_motion", reverse_motion),
    ("loop_overrun", loop_overrun),
    ("heartbeat", heartbeat),
)
