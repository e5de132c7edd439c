"""The twin's integrator: one numba call advances the plant over one control period.

Fixed substep h <= P_H (the period is split into n = ceil(dt / P_H) equal substeps, so every
call ends exactly at t + dt). Per substep, in this order:

1. valves: PWM, armature and spool of all 8 valves, event-exact (mean lift over the substep),
   then fault overrides (stuck open / closed);
2. forces at the current state: couple forces (lobe geometry, bladder, Dahl hysteresis,
   viscous), mass flows (ISO 6358, signed) at the current pressures, patient torque, joint
   friction and stops, J^T F_ext;
3. mechanics by semi-implicit (symplectic) Euler: qd += h qdd(q, qd); q += h qd_new;
4. pressures at the new contraction: polytropic volume change applied exactly, then the
   flows; Dahl state from the contraction step (exact); supply pressure (first-order, droop
   with flow, decay on a supply-loss fault);
5. bookkeeping: air mass in/out, actuator / human / friction work, history ring buffer
   (time, q for the sensor delay; reflex commands for the reflex delay).

Why this integrator (docs/twin.md): the fastest dynamics at 0.1 ms are well resolved (stops
~50 Hz, pressure laminar patch tau >~ 10 ms, Coulomb tanh and stops damping well inside the
explicit stability limit), symplectic Euler keeps the energy of the lossless mechanics bounded
(no drift), and the exact polytropic update makes the closed-valve chamber a true potential so
the energy check is meaningful. RK4 would cost 4x per step for accuracy the model's
uncertainty does not warrant.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from controller.plant._jit import njit
from controller.plant.human import human_torque
from controller.plant.layout import (
    B_Q,
    B_T,
    BAD_DUTY,
    DIVERGED,
    F_SUPT,
    F_VMODE,
    F_VT,
    OK,
    P_AIN,
    P_AOUT,
    P_AVOL,
    P_BLAM,
    P_DELTA,
    P_DROOP,
    P_H,
    P_HON,
    P_LATCH,
    P_PATM,
    P_PREG,
    P_R,
    P_RGAS,
    P_RHO0,
    P_T0,
    P_TAUA,
    P_TAUL,
    P_TAUS,
    P_TS,
    P_VB,
    P_VC,
    P_VM,
    P_X0,
    P_XSIGN,
    S_BIDX,
    S_DUTY,
    S_FC,
    S_MIN,
    S_MOUT,
    S_MSUP,
    S_P,
    S_PS,
    S_Q,
    S_QD,
    S_SAVG,
    S_STEPS,
    S_T,
    S_TAUA,
    S_TAUH,
    S_WACT,
    S_WDIS,
    S_WHUM,
    S_Z,
    U_FEXT,
)
from controller.plant.mechanics import dynamics, external_torque, joint_passive
from controller.plant.muscle import couple_force, couple_volume, dahl_update
from controller.plant.valves import chamber_update, mass_flow, valve_advance, valve_restream

__all__ = ["advance"]

Arr = npt.NDArray[np.float64]


@njit
def advance(st: Arr, pr: Arr, tab: Arr, buf: Arr, flt: Arr, u: Arr, duty: Arr, t1: float) -> int:
    """Integrate the plant from st[S_T] to t1 (s) with valve duties ``duty`` (8,), latched at
    each PWM period start. Returns OK, BAD_DUTY (nothing integrated) or DIVERGED."""
    for k in range(8):
        d: float = duty[k]
        if not (d >= 0.0 and d <= 1.0):
            return BAD_DUTY
    t_start: float = st[S_T]
    span = t1 - t_start
    if span <= 0.0:
        return OK
    n = math.ceil(span / pr[P_H] - 1e-9)
    n = max(n, 1)
    h = span / n
    nbuf = buf.shape[1]
    r: float = pr[P_R]
    patm: float = pr[P_PATM]
    blam: float = pr[P_BLAM]
    vm: float = pr[P_VM]
    rho0: float = pr[P_RHO0]
    kt = math.sqrt(pr[P_T0] / pr[P_TS])
    rt = pr[P_RGAS] * pr[P_TS]
    human_on = pr[P_HON] > 0.5
    ka = 1.0 - math.exp(-h / pr[P_TAUA])  # reflex activation step
    ks_reg = 1.0 - math.exp(-h / pr[P_TAUS])  # supply pressure steps (regulated / lost)
    ks_loss = 1.0 - math.exp(-h / pr[P_TAUL])
    x_old = np.empty(4)
    v_cur = np.empty(4)  # couple volume and muscle A_g at the current state, carried over
    a_cur = np.empty(4)  # from the end of one substep to the start of the next
    m_in = np.empty(4)
    m_out = np.empty(4)
    for c in range(4):
        q = st[S_Q] if c < 2 else st[S_Q + 1]
        v_cur[c], a_cur[c] = couple_volume(pr, tab, c, pr[P_X0 + c] + pr[P_XSIGN + c] * r * q)
    if pr[P_LATCH] < 0.5:
        for k in range(8):
            if duty[k] != st[S_DUTY + k]:
                valve_restream(st, pr, k, duty[k], t_start)
    for step in range(n):
        t = t_start + step * h
        tn = t1 if step == n - 1 else t_start + (step + 1) * h
        hs = tn - t
        for k in range(8):
            s_eff = valve_advance(st, pr, k, duty[k], t, tn) / hs
            mode: float = flt[F_VMODE + k]
            if mode > 0.5 and t >= flt[F_VT + k]:
                s_eff = 1.0 if mode < 1.5 else 0.0
            st[S_SAVG + k] = s_eff
        q0: float = st[S_Q]
        q1: float = st[S_Q + 1]
        qd0: float = st[S_QD]
        qd1: float = st[S_QD + 1]
        ps: float = st[S_PS]
        ta0 = 0.0
        ta1 = 0.0
        m_sup = 0.0
        for c in range(4):
            sg: float = pr[P_XSIGN + c]
            q = q0 if c < 2 else q1
            qd = qd0 if c < 2 else qd1
            x = pr[P_X0 + c] + sg * r * q
            pc: float = st[S_P + c]
            f = couple_force(pr, c, x, sg * r * qd, pc - patm, st[S_Z + c], a_cur[c])
            st[S_FC + c] = f
            x_old[c] = x
            if c < 2:
                ta0 += sg * r * f
            else:
                ta1 += sg * r * f
            ks = 2 * c
            ke = 2 * c + 1
            ms = mass_flow(
                pr[P_VC + ks] * st[S_SAVG + ks], pr[P_VB + ks], blam, vm, ps, pc, rho0, kt
            )
            me = mass_flow(
                pr[P_VC + ke] * st[S_SAVG + ke], pr[P_VB + ke], blam, vm, pc, patm, rho0, kt
            )
            m_in[c] = max(ms, 0.0) + max(-me, 0.0)
            m_out[c] = max(-ms, 0.0) + max(me, 0.0)
            m_sup += ms
        col = int(st[S_BIDX]) + 1
        if col >= nbuf:
            col = 0
        th0 = 0.0
        th1 = 0.0
        if human_on:
            frac = (t - t_start) / span
            th0, th1 = human_torque(st, pr, buf, col, nbuf, u, frac, t, ka, q0, q1, qd0, qd1)
        tf0 = joint_passive(pr, 0, q0, qd0)
        tf1 = joint_passive(pr, 1, q1, qd1)
        te0, te1 = external_torque(pr, q0, q1, u[U_FEXT], u[U_FEXT + 1])
        a0, a1 = dynamics(pr, q0, q1, qd0, qd1, ta0 + th0 + tf0 + te0, ta1 + th1 + tf1 + te1)
        qd0n = qd0 + hs * a0
        qd1n = qd1 + hs * a1
        q0n = q0 + hs * qd0n
        q1n = q1 + hs * qd1n
        dq0 = q0n - q0
        dq1 = q1n - q1
        st[S_WACT] += ta0 * dq0 + ta1 * dq1
        st[S_WHUM] += th0 * dq0 + th1 * dq1
        st[S_WDIS] += tf0 * dq0 + tf1 * dq1
        for c in range(4):
            qn = q0n if c < 2 else q1n
            xn = pr[P_X0 + c] + pr[P_XSIGN + c] * r * qn
            vn, an = couple_volume(pr, tab, c, xn)
            st[S_P + c] = chamber_update(
                st[S_P + c], v_cur[c], vn, m_in[c], m_out[c], pr[P_AIN], pr[P_AOUT],
                pr[P_AVOL], rt, hs,
            )  # fmt: skip
            v_cur[c] = vn
            a_cur[c] = an
            if xn != x_old[c]:
                st[S_Z + c] = dahl_update(st[S_Z + c], xn - x_old[c], pr[P_DELTA + c])
            st[S_MIN + c] += m_in[c] * hs
            st[S_MOUT + c] += m_out[c] * hs
        target: float = pr[P_PREG] - pr[P_DROOP] * max(m_sup, 0.0)
        k_sup = ks_reg
        if t >= flt[F_SUPT]:
            target = patm
            k_sup = ks_loss
        st[S_PS] = ps + k_sup * (target - ps)
        st[S_MSUP] += m_sup * hs
        st[S_Q] = q0n
        st[S_Q + 1] = q1n
        st[S_QD] = qd0n
        st[S_QD + 1] = qd1n
        st[S_TAUH] = th0
        st[S_TAUH + 1] = th1
        st[S_TAUA] = ta0
        st[S_TAUA + 1] = ta1
        st[S_T] = tn
        buf[B_T, col] = tn
        buf[B_Q, col] = q0n
        buf[B_Q + 1, col] = q1n
        st[S_BIDX] = col
        st[S_STEPS] += 1
    for i in range(S_P + 4):
        if not math.isfinite(st[i]):
            return DIVERGED
    return OK
