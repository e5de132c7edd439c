"""Kernel of the patient model: the torque the patient applies to the joints (N m).

tau_human = -tau_pass(q, qd) + tau_reflex + tau_vol + tau_tremor, per joint (structure and
signs in controller.plant.patient). The reflex command of each group is written into the
history ring buffer and read back ``P_NRD`` substeps later (the reflex delay); activation is
first order with time constant ``P_TAUA`` (exact discretisation).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.plant._jit import njit
from controller.plant.layout import (
    B_ACMD,
    P_BH,
    P_DH,
    P_GP,
    P_GV,
    P_K0,
    P_KH,
    P_LAM0,
    P_MU,
    P_NRD,
    P_QAHI,
    P_QALO,
    P_QREST,
    P_RON,
    P_TE,
    P_TMAX,
    P_TRA,
    P_TRF,
    P_TRPH,
    P_TVMAX,
    P_VON,
    P_VTH,
    P_WEND,
    S_ACT,
    U_EFFORT,
    U_INT0,
    U_INT1,
)

__all__ = ["human_torque", "passive_torque"]

Arr = npt.NDArray[np.float64]


@njit
def passive_torque(pr: Arr, i: int, q: float, qd: float) -> float:
    """Resistive passive torque of joint i (N m; the patient applies minus this)."""
    w: float = pr[P_WEND + i]
    te: float = pr[P_TE + i]
    # exponents are capped so a wild state cannot overflow before the divergence check
    e_hi = math.exp(min((q - pr[P_QAHI + i]) / w, 30.0))
    e_lo = math.exp(min((pr[P_QALO + i] - q) / w, 30.0))
    out: float = pr[P_K0 + i] * (q - pr[P_QREST + i]) + pr[P_BH + i] * qd + te * (e_hi - e_lo)
    return out


@njit
def human_torque(
    st: Arr,
    pr: Arr,
    buf: Arr,
    col: int,
    nbuf: int,
    u: Arr,
    frac: float,
    t: float,
    ka: float,
    q0: float,
    q1: float,
    qd0: float,
    qd1: float,
) -> tuple[float, float]:
    """Patient torque on (shoulder, elbow) for one substep starting at t; ``col`` is the
    history column of this substep (reflex commands are stored there), ``frac`` the position
    of t inside the control period (intent interpolation) and ``ka`` = 1 - exp(-h / tau_a)
    the activation step of the substep h."""
    tau0 = -passive_torque(pr, 0, q0, qd0)
    tau1 = -passive_torque(pr, 1, q1, qd1)
    # stretch reflexes: group g on joint g // 2, flexors (g even) / extensors (g odd)
    nrd = int(pr[P_NRD])
    dcol = col - nrd
    if dcol < 0:
        dcol += nbuf
    for g in range(4):
        j = g // 2
        q = q0 if j == 0 else q1
        qd = qd0 if j == 0 else qd1
        if pr[P_RON + g] < 0.5:
            buf[B_ACMD + g, col] = 0.0
            continue
        if g % 2 == 0:
            stretch = pr[P_QAHI + j] - q
            v = -qd
            sign = 1.0
        else:
            stretch = q - pr[P_QALO + j]
            v = qd
            sign = -1.0
        lam = pr[P_LAM0 + g] - pr[P_MU + g] * v
        cmd = pr[P_GV + g] * max(0.0, v - pr[P_VTH + g]) + pr[P_GP + g] * max(0.0, stretch - lam)
        buf[B_ACMD + g, col] = cmd
        a = st[S_ACT + g] + ka * (buf[B_ACMD + g, dcol] - st[S_ACT + g])
        st[S_ACT + g] = a
        torque = sign * min(pr[P_TMAX + g], a)
        if j == 0:
            tau0 += torque
        else:
            tau1 += torque
    # voluntary torque towards the (linearly interpolated) intent
    if pr[P_VON] > 0.5:
        eff: float = u[U_EFFORT]
        for j in range(2):
            q = q0 if j == 0 else q1
            qd = qd0 if j == 0 else qd1
            qi = u[U_INT0 + j] + frac * (u[U_INT1 + j] - u[U_INT0 + j])
            tv = pr[P_KH + j] * (qi - q) - pr[P_DH + j] * qd
            tm: float = pr[P_TVMAX + j]
            tv = eff * min(tm, max(-tm, tv))
            if j == 0:
                tau0 += tv
            else:
                tau1 += tv
    # tremor
    tau0 += pr[P_TRA] * math.sin(2.0 * math.pi * pr[P_TRF] * t + pr[P_TRPH])
    tau1 += pr[P_TRA + 1] * math.sin(2.0 * math.pi * pr[P_TRF + 1] * t + pr[P_TRPH + 1])
    return tau0, tau1
