"""Sensors as the DAQ sees them (plant-model.md section 5).

Potentiometer per joint: 340 deg electrical arc on ``P_VREF`` volts, mounted so that the middle
of the joint's machine range sits at mid-track (plus a mounting offset). The measurement chain
on the TRUE angle, delayed by the transport delay (linear interpolation in the substep
history):

    u  = 1/2 + (theta(t - delay) + jump + mount - q_mid) / arc        travel fraction
    u' = clip(u + e_lin(u), 0, 1)                                     independent linearity
    V  = V_ref u' / (1 + (R_pot / R_in) u' (1 - u'))                  DAQ input loading
    V  = quantise(V + noise, ADC bits over +-range)                   white noise, ADC
    q_meas = q_mid + (V / V_ref - 1/2) arc                            the driver's nominal map

so the measured angle carries the linearity, loading, offset, noise and quantisation errors
of a real unit; a dropout (open wiper) reads 0 V, a jump adds a step to the shaft angle.
Pressure transducers (optional, per couple + supply) read gauge pressure + offset + noise,
quantised to 12 bits of full scale and clipped to [0, FS].
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.plant._jit import njit
from controller.plant.layout import (
    B_Q,
    B_T,
    F_DROPT,
    F_JUMP,
    F_JUMPT,
    O_P,
    O_PS,
    O_Q,
    O_VOLTS,
    P_ADCLO,
    P_ARC,
    P_DELAY,
    P_LINA,
    P_LINC,
    P_LINP,
    P_LOAD,
    P_LSB,
    P_MOUNT,
    P_NCODE,
    P_NOISE,
    P_PATM,
    P_PFS,
    P_PNOISE,
    P_POFF,
    P_QMID,
    P_VREF,
    S_BIDX,
    S_NIDX,
    S_P,
    S_PS,
)

__all__ = ["N_NOISE_PER_READ", "delayed_q", "pot_volts", "sense"]

Arr = npt.NDArray[np.float64]
N_NOISE_PER_READ = 7
PRESSURE_CODES = 4096.0


@njit
def delayed_q(st: Arr, buf: Arr, nbuf: int, ts: float) -> tuple[float, float]:
    """True joint angles at time ts from the substep history (held at the oldest entry)."""
    k = int(st[S_BIDX])
    if buf[B_T, k] <= ts:
        qa: float = buf[B_Q, k]
        qb: float = buf[B_Q + 1, k]
        return qa, qb
    for _ in range(nbuf - 1):
        kp = k - 1 if k > 0 else nbuf - 1
        tp: float = buf[B_T, kp]
        if tp <= ts:
            w = (ts - tp) / (buf[B_T, k] - tp)
            q0 = buf[B_Q, kp] + w * (buf[B_Q, k] - buf[B_Q, kp])
            q1 = buf[B_Q + 1, kp] + w * (buf[B_Q + 1, k] - buf[B_Q + 1, kp])
            return q0, q1
        k = kp
    qo: float = buf[B_Q, k]
    qp: float = buf[B_Q + 1, k]
    return qo, qp


@njit
def pot_volts(pr: Arr, j: int, theta: float) -> float:
    """Noise-free wiper voltage of joint j's potentiometer at shaft angle theta (rad)."""
    u = 0.5 + (theta + pr[P_MOUNT + j] - pr[P_QMID + j]) / pr[P_ARC]
    e = -(pr[P_LINC + 2 * j] + pr[P_LINC + 2 * j + 1] * u)
    for k in range(4):
        e += pr[P_LINA + 4 * j + k] * math.sin(2.0 * math.pi * (k + 1) * u + pr[P_LINP + 4 * j + k])
    ue = min(1.0, max(0.0, u + e))
    out: float = pr[P_VREF] * ue / (1.0 + pr[P_LOAD] * ue * (1.0 - ue))
    return out


@njit
def _quantise(pr: Arr, v: float) -> float:
    code = math.floor((v - pr[P_ADCLO]) / pr[P_LSB] + 0.5)
    code = min(pr[P_NCODE] - 1.0, max(0.0, code))
    out: float = pr[P_ADCLO] + code * pr[P_LSB]
    return out


@njit
def sense(st: Arr, pr: Arr, buf: Arr, flt: Arr, noise: Arr, out: Arr, t: float, nbuf: int) -> None:
    """Fill ``out`` (layout O_*) with the sample taken at time t; consumes
    N_NOISE_PER_READ standard normals from ``noise`` starting at S_NIDX."""
    n = int(st[S_NIDX])
    qd0, qd1 = delayed_q(st, buf, nbuf, t - pr[P_DELAY])
    for j in range(2):
        theta = qd0 if j == 0 else qd1
        if t >= flt[F_JUMPT + j]:
            theta += flt[F_JUMP + j]
        v = pot_volts(pr, j, theta)
        if t >= flt[F_DROPT + j]:
            v = 0.0
        v = _quantise(pr, v + pr[P_NOISE] * noise[n + j])
        out[O_VOLTS + j] = v
        out[O_Q + j] = pr[P_QMID + j] + (v / pr[P_VREF] - 0.5) * pr[P_ARC]
    fs: float = pr[P_PFS]
    lsb = fs / PRESSURE_CODES
    for c in range(5):
        pg = (st[S_P + c] if c < 4 else st[S_PS]) - pr[P_PATM]
        pm = pg + pr[P_POFF + c] + pr[P_PNOISE] * noise[n + 2 + c]
        pm = min(fs, max(0.0, math.floor(pm / lsb + 0.5) * lsb))
        if c < 4:
            out[O_P + c] = pm
        else:
            out[O_PS] = pm
    st[S_NIDX] = n + N_NOISE_PER_READ
