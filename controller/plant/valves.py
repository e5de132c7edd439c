"""On/off valves, ISO 6358 flow and chamber pressure (plant-model.md sections 3.1, 3.3, 3.4).

PWM and spool (per valve k, section 3.3). The driver latches the commanded duty d at the start
of each PWM period (period T = 1/f_PWM) and drives the coil on for d T (or, with streamed PWM,
:func:`valve_restream` applies a new duty at once inside the running period). The armature follows
the coil with dead times: it starts moving t_on after a rising edge if the coil is still on
(shorter pulses do nothing: the duty dead zone t_on / T); after a falling edge it keeps being
driven for t_off * s (s = spool lift at the edge: a spool that had barely lifted has little
holding current to lose: the "ballistic" partial opening of short pulses), then returns. The
spool moves at 1/t_stroke. Everything is event-exact: :func:`valve_advance` integrates the
piecewise-linear spool lift between the PWM and armature events inside a substep and returns
the mean lift, so duty resolution is not limited by the substep. Effective conductance = s C.

Flow (section 3.1): q_m = C rho0 p_up sqrt(T0 / T_up) phi(p_down / p_up) with phi = 1 when
choked (r <= b), [1 - ((r - b) / (1 - b))^2]^m when subsonic, and linear in (1 - r) through
zero above the laminar ratio beta_lam. Flow is signed (either direction through the orifice).

Chamber (section 3.4, polytropic): dp/dt = (R T / V) (a_in m_in - a_out m_out) - a p/V dV/dt.
:func:`chamber_update` applies the volume term exactly over the substep (p V^a = const) and the
flow term explicitly; with a = a_in = a_out = 1 the air mass p V / (R T) is conserved to
rounding.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.plant._jit import njit
from controller.plant.layout import (
    P_TOFF,
    P_TON,
    P_TPWM,
    P_TSTR,
    S_COIL,
    S_DRV,
    S_DUTY,
    S_SP,
    S_TDRV,
    S_TFALL,
    S_TPER,
)

__all__ = ["chamber_update", "flow_phi", "mass_flow", "valve_advance", "valve_restream"]

Arr = npt.NDArray[np.float64]
P_MIN_ABS = 1000.0  # Pa: numerical floor of a chamber's absolute pressure


@njit
def flow_phi(r: float, b: float, blam: float, m: float) -> float:
    """ISO 6358 flow function phi(r) for the pressure ratio r = p_down / p_up in [0, 1]."""
    if r <= b:
        return 1.0
    if r <= blam:
        w = (r - b) / (1.0 - b)
        return math.sqrt(1.0 - w * w) if m == 0.5 else float((1.0 - w * w) ** m)
    w = (blam - b) / (1.0 - b)
    base = math.sqrt(1.0 - w * w) if m == 0.5 else float((1.0 - w * w) ** m)
    return base * (1.0 - r) / (1.0 - blam)


@njit
def mass_flow(
    c: float, b: float, blam: float, m: float, pa: float, pb: float, rho0: float, k_t: float
) -> float:
    """Signed mass flow (kg/s) from port a to port b (absolute Pa) through sonic conductance
    c (m^3/(s Pa)); k_t = sqrt(T0 / T_upstream)."""
    if c <= 0.0:
        return 0.0
    if pa >= pb:
        return c * rho0 * pa * k_t * flow_phi(pb / pa, b, blam, m)
    return -c * rho0 * pb * k_t * flow_phi(pa / pb, b, blam, m)


@njit
def chamber_update(
    p: float,
    v_old: float,
    v_new: float,
    m_in: float,
    m_out: float,
    a_in: float,
    a_out: float,
    a_vol: float,
    rt: float,
    h: float,
) -> float:
    """Absolute pressure after a substep h (s): polytropic volume change v_old -> v_new (m^3),
    then inflow m_in and outflow m_out (kg/s, both >= 0); rt = R T (J/kg)."""
    if v_old != v_new:
        p = p * (v_old / v_new) ** a_vol
    p += rt / v_new * (a_in * m_in - a_out * m_out) * h
    return max(p, P_MIN_ABS)


@njit
def _move(s: float, drv: float, rate: float, dt: float) -> tuple[float, float]:
    """Spool lift after dt moving towards drv at ``rate`` (1/s), and its integral over dt."""
    if drv > 0.5:
        tau = (1.0 - s) / rate
        if dt <= tau:
            return s + rate * dt, s * dt + 0.5 * rate * dt * dt
        return 1.0, s * tau + 0.5 * rate * tau * tau + (dt - tau)
    tau = s / rate
    if dt <= tau:
        return s - rate * dt, s * dt - 0.5 * rate * dt * dt
    return 0.0, s * tau - 0.5 * rate * tau * tau


@njit
def _coil_on(st: Arr, pr: Arr, k: int, te: float) -> None:
    st[S_COIL + k] = 1.0
    if st[S_DRV + k] < 0.5:
        st[S_TDRV + k] = te + pr[P_TON + k]
    else:
        st[S_TDRV + k] = math.inf  # re-energised during the off delay: stays driven


@njit
def _coil_off(st: Arr, pr: Arr, k: int, te: float) -> None:
    st[S_COIL + k] = 0.0
    if st[S_DRV + k] < 0.5:
        st[S_TDRV + k] = math.inf  # pulse shorter than the on dead time: never pulls in
    else:
        lift: float = st[S_SP + k]
        st[S_TDRV + k] = te + pr[P_TOFF + k] * min(1.0, lift)


@njit
def valve_advance(st: Arr, pr: Arr, k: int, duty: float, t0: float, t1: float) -> float:
    """Advance valve k's PWM, armature and spool from t0 to t1 (s) with commanded ``duty``
    (latched at each period start inside the interval). Returns the integral of the spool lift
    over [t0, t1) (s); divide by t1 - t0 for the mean opening."""
    period: float = pr[P_TPWM]
    rate = 1.0 / pr[P_TSTR + k]
    tc = t0
    acc = 0.0
    for _ in range(64):  # at most a few events per substep; bounded for safety
        tper: float = st[S_TPER + k]
        tfall: float = st[S_TFALL + k]
        tdrv: float = st[S_TDRV + k]
        te = min(tper, min(tfall, tdrv))
        if te >= t1:
            break
        if te > tc:
            s_new, integ = _move(st[S_SP + k], st[S_DRV + k], rate, te - tc)
            st[S_SP + k] = s_new
            acc += integ
            tc = te
        if tdrv == te:
            st[S_DRV + k] = 1.0 - st[S_DRV + k]
            st[S_TDRV + k] = math.inf
        elif tfall == te:
            st[S_TFALL + k] = math.inf
            _coil_off(st, pr, k, te)
        else:
            st[S_DUTY + k] = duty
            st[S_TPER + k] = te + period
            if duty > 0.0:
                if st[S_COIL + k] < 0.5:
                    _coil_on(st, pr, k, te)
                st[S_TFALL + k] = te + duty * period if duty < 1.0 else math.inf
            else:
                st[S_TFALL + k] = math.inf
                if st[S_COIL + k] > 0.5:
                    _coil_off(st, pr, k, te)
    if t1 > tc:
        s_new, integ = _move(st[S_SP + k], st[S_DRV + k], rate, t1 - tc)
        st[S_SP + k] = s_new
        acc += integ
    return acc


@njit
def valve_restream(st: Arr, pr: Arr, k: int, duty: float, t0: float) -> None:
    """Streamed PWM (``P_LATCH`` = 0): apply a new duty at t0 inside the running period, as a
    buffered digital-output pattern "on while phase < duty" does: the coil switches at t0 if
    the new duty says so, and the falling edge moves to the new duty's position."""
    period: float = pr[P_TPWM]
    start = st[S_TPER + k] - period  # start of the running PWM period
    st[S_DUTY + k] = duty
    on = duty > 0.0 and t0 - start < duty * period
    if on:
        if st[S_COIL + k] < 0.5:
            _coil_on(st, pr, k, t0)
        st[S_TFALL + k] = start + duty * period if duty < 1.0 else math.inf
    else:
        if st[S_COIL + k] > 0.5:
            _coil_off(st, pr, k, t0)
        st[S_TFALL + k] = math.inf
