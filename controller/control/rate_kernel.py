"""The rate form's tick as one numba kernel (:meth:`RateFormController.update`'s fast path).

:func:`rate_tick` does, in one call, what the array reference
(:meth:`~controller.control.rate_form.RateFormController.update_reference`) does per tick:
pressure estimate (measured, or the open-loop observer's prediction), feed-forward couple
pressures ``lead`` s ahead (gravity + inertia through the approximate muscle model with
co-contraction), the queue of pressure increments (plus the velocity-damping increments), the
valve-model inverse that delivers them, the dead-zone-compensated feedback and the final
clip. A per-joint feedback law that is not a table (a Python callable) is evaluated by the
caller and passed in as two numbers: it depends on the input only, so evaluating it first
changes nothing but the state left behind when it raises.

State and parameters live in preallocated float64 arrays (layout below), packed once by
:func:`pack_params` (the controller repacks when a tunable changes): no allocation per tick.
The arithmetic is written in the same order as ``update_reference``, the oracle
(tests/controller/control/test_ctl_fastpath.py compares the two within 1e-9).

Everything the kernel calls is in this module: numba's on-disk cache (``cache=True``, written to
``__pycache__`` beside this file, or numba's user cache dir when that is read-only) keys a
compiled function on its own source file only.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, TypeVar, cast

import numba
import numpy as np
import numpy.typing as npt

__all__ = ["NO_TABLE", "N_PARAMS", "N_STATE", "pack_params", "pack_table", "rate_tick"]

FloatArray = npt.NDArray[np.float64]
F = TypeVar("F", bound=Callable[..., Any])


def _njit(fn: F) -> F:
    """``numba.njit(cache=True)`` keeping ``fn``'s type for mypy (compiled on first use)."""
    return cast(F, numba.njit(cache=True)(fn))


P_ATM_K = 101325.0  # = controller.control.pressure.P_ATM (checked by pack_params)

# ---------------------------------------------------------------- state layout (st)
S_P = 0  # (4) observer pressures, gauge Pa
S_V = 4  # (4) observer volumes at the last predict/reset, m^3
S_HAS_V = 8  # 1.0 when S_V is set
S_QUEUE = 9  # (4) pressure still to be delivered, Pa
S_PFF_PREV = 13  # (4) previous feed-forward pressures
S_HAS_PFF = 17
S_ED_PREV = 18  # (2) previous dead-banded velocity errors
S_HAS_ED = 20
S_U = 21  # (4) last couple commands
S_STARTED = 25
S_LAST_PFF = 26  # (4)
S_LAST_UFB = 30  # (4)
S_VOL = 34  # (4) scratch: couple volumes at q
S_VC_PREV = 38  # (4) couple volumes at the previous tick's feed-forward point (compression)
S_HAS_VC = 42  # 1.0 when S_VC_PREV is set
S_QFF = 43  # (2) scratch: the feed-forward point (reference ``lead`` s ahead), rad
N_STATE = 45

# ---------------------------------------------------------------- parameter layout (pr)
R_PS = 0  # supply + P_ATM
R_CRIT = 1
R_CR = 2  # conductance * RHO0 (the guess's single one; the kernels use R_CV per valve)
R_NRT = 3  # polytropic * R_AIR * T
R_POLY = 4
R_SUPPLY = 5
R_D0 = 6  # dead duty
R_VOL = 7  # (2 x 11) couple volume geometry per joint
VOL_N = 11
R_G = 29  # (2) gravity gains (proximal, distal)
R_M = 31  # (4) inertia terms m_a, m_b, m22, h0
R_INERTIA = 35
R_MUS = 36  # (2 x 10) approximate muscle pair per joint
MUS_N = 10
R_USE_FF = 56
R_LEAD = 57
R_TQ = 58
R_PFLOOR = 59
R_MIN_DUTY = 60
R_E_BAND = 61
R_DAMP = 62  # (2)
R_DAMP_BAND = 64
R_FRIC = 65  # (2) Coulomb friction feed-forward per joint, N m
R_FRIC_V = 67  # its tanh velocity scale, rad/s
R_GAIN = 68  # (2)
R_COMPRESS = 70  # (2) gain of the compression increments per joint (0 = off)
R_COMPRESS_P0 = 72  # the pressure offset of the compression increments, Pa
R_LAG_BOOST = 73  # (2) feedback boost per radian of lag beyond the band, per joint (0 = off)
R_LAG_BAND = 75  # the lag boost's band, rad
R_CV = 76  # (8) per valve: sonic conductance * RHO0 (couple c: supply 2 c, exhaust 2 c + 1)
N_PARAMS = 84

# ---------------------------------------------------------------- law table layout (tab)
T_HAS = 0  # 1.0: the per-joint law is the table lookup below; 0.0: law0/law1 are given
T_KE = 1  # (2) error gain per joint
T_KD = 3  # (2) error-rate gain per joint
T_OFF = 5  # (2) start of each joint's CompiledFuzzy.packed() block
T_HEAD = 7

#: tick status: OK, or the table input (0 error, 1 error rate) of joint j that was NaN,
#: as BAD_INPUT + 2 j + input (nothing was changed)
OK = 0
BAD_INPUT = 1

_SIG = (
    "int64(float64[::1], float64[::1], float64[::1], float64[:], float64[:], float64[:], "
    "float64[:], float64[:], float64[:], boolean, float64, float64, float64, float64)"
)


def pack_table(
    tables: Sequence[FloatArray], k_e: Sequence[float], k_d: Sequence[float]
) -> FloatArray:
    """The law table vector: per joint ``f_j(k_e[j] e, k_d[j] e_dot)`` with ``tables[j]`` from
    :meth:`controller.fuzzy.compiled.CompiledFuzzy.packed`."""
    if len(tables) != 2 or len(k_e) != 2 or len(k_d) != 2:
        raise ValueError("rate kernel: a table law needs two tables and two gains of each kind")
    head = np.zeros(T_HEAD)
    head[T_HAS] = 1.0
    head[T_KE : T_KE + 2] = k_e
    head[T_KD : T_KD + 2] = k_d
    head[T_OFF] = T_HEAD
    head[T_OFF + 1] = T_HEAD + tables[0].size
    return np.ascontiguousarray(np.concatenate([head, tables[0], tables[1]]))


#: the law table vector of a law the kernel does not evaluate (law0/law1 are given)
NO_TABLE = np.zeros(T_HEAD)


def pack_params(
    pneumatics: Sequence[float],
    vol: Sequence[Sequence[float]],
    gravity: Sequence[float],
    inertia_terms: Sequence[float],
    inertia: bool,
    muscles: Sequence[Sequence[float]],
    tunables: Sequence[float],
    valves: Sequence[float],
) -> FloatArray:
    """The kernel's parameter vector. ``pneumatics`` = (p_atm, supply + p_atm, critical ratio,
    conductance rho0, n R T, polytropic, supply, dead duty); ``vol`` per joint the 11 numbers
    of the couple volume geometry (RateFormController._prepare_fast); ``muscles`` per joint
    (q_min, q_max, x_max, a0, gamma, p_max, k_el, slack_fraction, n, r); ``tunables`` =
    (use_ff, lead, t_q, p_floor, min_duty, e_deadband, damping0, damping1, damping_band,
    friction0, friction1, friction_v, gain0, gain1, compress0, compress1, compress_p0,
    lag_boost0, lag_boost1, lag_boost_band);
    ``valves`` the 8 per-valve conductances rho0 (supply, exhaust per couple; the
    ``pneumatics`` one is not used by the kernels)."""
    if len(pneumatics) != 8 or pneumatics[0] != P_ATM_K:
        raise ValueError(f"rate kernel assumes P_ATM = {P_ATM_K} Pa, got {pneumatics[0]}")
    pr = np.zeros(N_PARAMS)
    pr[R_PS : R_D0 + 1] = pneumatics[1:]
    if len(gravity) != 2 or len(inertia_terms) != 4:
        raise ValueError("rate kernel: wrong number of feed-forward parameters")
    for j in (0, 1):
        if len(vol[j]) != VOL_N or len(muscles[j]) != MUS_N:
            raise ValueError("rate kernel: wrong number of joint parameters")
        pr[R_VOL + VOL_N * j : R_VOL + VOL_N * (j + 1)] = vol[j]
        pr[R_MUS + MUS_N * j : R_MUS + MUS_N * (j + 1)] = muscles[j]
    pr[R_G : R_G + 2] = gravity
    pr[R_M : R_M + 4] = inertia_terms
    pr[R_INERTIA] = 1.0 if inertia else 0.0
    if len(tunables) != R_CV - R_USE_FF or len(valves) != 8:
        raise ValueError("rate kernel: wrong number of tunables or valve conductances")
    pr[R_USE_FF:R_CV] = tunables
    pr[R_CV:] = valves
    return pr


# ------------------------------------------------------------------------ kernels
@_njit
def _phi(r: float, b: float) -> float:
    """= controller.control.pressure._phi (ISO 6358 flow function)."""
    if r <= b:
        return 1.0
    if r >= 1.0:
        return 0.0
    z = (r - b) / (1.0 - b)
    w = 1.0 - z * z
    return math.sqrt(w if w > 0.0 else 0.0)


@_njit
def _lookup(tab: FloatArray, b: int, x: float, y: float) -> tuple[float, int]:
    """The 2-input table at tab[b:] (CompiledFuzzy.packed) at (x, y): (value, status) with
    status 0, or 1 / 2 when x / y is NaN (= controller.fuzzy.compiled._make_2d_single)."""
    lox = tab[b]
    ihx = tab[b + 1]
    nx = int(tab[b + 2])
    loy = tab[b + 3]
    ihy = tab[b + 4]
    ny = int(tab[b + 5])
    z = b + 7
    tx = (x - lox) * ihx
    if tx > 0.0:
        if tx < nx:
            i = int(tx)
            fx = tx - i
        else:
            i = nx - 1
            fx = 1.0
    elif tx <= 0.0:
        i = 0
        fx = 0.0
    else:
        return 0.0, 1
    ty = (y - loy) * ihy
    if ty > 0.0:
        if ty < ny:
            j = int(ty)
            fy = ty - j
        else:
            j = ny - 1
            fy = 1.0
    elif ty <= 0.0:
        j = 0
        fy = 0.0
    else:
        return 0.0, 2
    stride = ny + 1
    k = z + i * stride + j
    z00 = tab[k]
    z11 = tab[k + stride + 1]
    if tab[b + 6] < 0.5:
        z10 = tab[k + stride]
        z01 = tab[k + 1]
        return z00 + fx * (z10 - z00) + fy * ((z01 - z00) + fx * (z11 - z10 - z01 + z00)), 0
    if tab[z + (nx + 1) * stride + i * ny + j] > 0.5:
        if fx >= fy:
            return z00 + fx * (tab[k + stride] - z00) + fy * (z11 - tab[k + stride]), 0
        return z00 + fy * (tab[k + 1] - z00) + fx * (z11 - tab[k + 1]), 0
    if fx + fy <= 1.0:
        return z00 + fx * (tab[k + stride] - z00) + fy * (tab[k + 1] - z00), 0
    return (
        z11 + (1.0 - fx) * (tab[k + 1] - z11) + (1.0 - fy) * (tab[k + stride] - z11),
        0,
    )


@_njit
def _volumes(pr: FloatArray, st: FloatArray, q0: float, q1: float) -> None:
    """Couple volumes (4,) m^3 at the joint angles into st[S_VOL:]
    (= controller.control.pressure.couple_volumes)."""
    for j in range(2):
        q = q0 if j == 0 else q1
        b = R_VOL + VOL_N * j
        lo = pr[b]
        hi = pr[b + 1]
        k = pr[b + 2]
        xm = pr[b + 3]
        mc = pr[b + 4]
        hseg = pr[b + 5]
        nseg = pr[b + 6]
        d0 = pr[b + 7]
        dd = pr[b + 8]
        n = pr[b + 9]
        dead = pr[b + 10]
        d02 = d0 * d0
        c = nseg * math.pi
        for side in range(2):
            x = (q - lo) * k if side == 0 else (hi - q) * k
            x = 0.0 if x < 0.0 else x
            x = xm if xm < x else x
            r = x / mc
            r = 0.0 if r < 0.0 else r
            r = 1.0 if r > 1.0 else r
            dmax = d0 + dd * math.sqrt(r)
            st[S_VOL + 2 * j + side] = (
                n * (c * (hseg - x / nseg) / 12.0 * (2.0 * dmax * dmax + d02)) + dead
            )


@_njit
def _pressures_for_torque(
    pr: FloatArray, j: int, q: float, tau: float, stiffness: float, p_floor: float
) -> tuple[float, float]:
    """= JointMuscles.pressures_for_torque (p_flex, p_ext), same arithmetic."""
    b = R_MUS + MUS_N * j
    q_min = pr[b]
    q_max = pr[b + 1]
    x_max = pr[b + 2]
    a0 = pr[b + 3]
    gamma = pr[b + 4]
    p_max = pr[b + 5]
    k_el = pr[b + 6]
    slack = pr[b + 7]
    nr = pr[b + 8] * pr[b + 9]
    kx = x_max / (q_max - q_min)
    xf = (q - q_min) * kx
    xf = 0.0 if xf < 0.0 else xf
    xf = x_max if x_max < xf else xf
    xe = (q_max - q) * kx
    xe = 0.0 if xe < 0.0 else xe
    xe = x_max if x_max < xe else xe
    sf = 1.0 - xf / x_max
    se = 1.0 - xe / x_max
    af = nr * (a0 * sf**gamma if sf > 0.0 else 0.0)
    ae = nr * (a0 * se**gamma if se > 0.0 else 0.0)
    af = 1e-9 if af < 1e-9 else af
    ae = 1e-9 if ae < 1e-9 else ae
    rf = xf / x_max
    rf = 0.0 if rf < 0.0 else rf
    rf = 1.0 if rf > 1.0 else rf
    re = xe / x_max
    re = 0.0 if re < 0.0 else re
    re = 1.0 if re > 1.0 else re
    ef = p_max * rf**k_el
    ee = p_max * re**k_el
    cap_f = p_max - ef
    cap_f = 0.0 if cap_f < 0.0 else cap_f
    cap_e = p_max - ee
    cap_e = 0.0 if cap_e < 0.0 else cap_e
    s = 0.0 if stiffness < 0.0 else stiffness
    s = 1.0 if s > 1.0 else s
    rest_f = cap_f - p_floor
    rest_e = cap_e - p_floor
    bf = (cap_f if cap_f < p_floor else p_floor) + s * 0.5 * (0.0 if rest_f < 0.0 else rest_f)
    be = (cap_e if cap_e < p_floor else p_floor) + s * 0.5 * (0.0 if rest_e < 0.0 else rest_e)
    d = (tau - (af * bf - ae * be)) / (af + ae)
    pf = bf + d
    pe = be - d
    raw_f = pf
    raw_e = pe
    if pe < 0.0:
        pe = 0.0
        pf = tau / af
    elif pf < 0.0:
        pf = 0.0
        pe = -tau / ae
    if pf > cap_f:
        pf = cap_f
        pe = (af * pf - tau) / ae
        pe = 0.0 if pe < 0.0 else pe
        pe = cap_e if cap_e < pe else pe
    elif pe > cap_e:
        pe = cap_e
        pf = (tau + ae * pe) / af
        pf = 0.0 if pf < 0.0 else pf
        pf = cap_f if cap_f < pf else pf
    pf = 0.0 if pf < 0.0 else pf
    pf = cap_f if cap_f < pf else pf
    pe = 0.0 if pe < 0.0 else pe
    pe = cap_e if cap_e < pe else pe
    if pf > 0.0:
        p_f = ef + pf
    else:
        p_f = ef + (0.0 if raw_f > 0.0 else raw_f)
        lo = slack * ef
        p_f = lo if lo > p_f else p_f
    if pe > 0.0:
        p_e = ee + pe
    else:
        p_e = ee + (0.0 if raw_e > 0.0 else raw_e)
        lo = slack * ee
        p_e = lo if lo > p_e else p_e
    return (p_max if p_max < p_f else p_f), (p_max if p_max < p_e else p_e)


@_njit
def _predict(pr: FloatArray, st: FloatArray, q0: float, q1: float, dt: float) -> None:
    """PressureObserver.predict on st in place."""
    _volumes(pr, st, q0, q1)
    has_v = st[S_HAS_V] > 0.5
    n_sub = max(1, math.ceil(dt / 0.002))
    h = dt / n_sub
    d0 = pr[R_D0]
    poly = pr[R_POLY]
    sup = pr[R_SUPPLY]
    ps = pr[R_PS]
    b = pr[R_CRIT]
    nrt = pr[R_NRT]
    for c in range(4):
        pc = st[S_P + c]
        cin = pr[R_CV + 2 * c]
        cout = pr[R_CV + 2 * c + 1]
        uc = st[S_U + c]
        s = abs(uc) - d0
        s = (s if s > 0.0 else 0.0) / (1.0 - d0)
        vc = st[S_VOL + c]
        vpc = st[S_V + c] if has_v else vc
        dv = (vc - vpc) / n_sub
        k = nrt / vc
        for _ in range(n_sub):
            pa = pc + P_ATM_K
            if pa < P_ATM_K:
                pa = P_ATM_K
            if uc > 0.0:
                rate = s * (k * (cin * ps * _phi(pa / ps, b)) if pa < ps else 0.0)
            else:
                rate = s * -(k * (cout * pa * _phi(P_ATM_K / pa, b)))
            pc += h * rate - poly * (pc + P_ATM_K) * dv / vc
            pc = 0.0 if pc < 0.0 else pc
            pc = sup if sup < pc else pc
        st[S_P + c] = pc
    for c in range(4):
        st[S_V + c] = st[S_VOL + c]
    st[S_HAS_V] = 1.0


@_njit
def _p_ff(
    pr: FloatArray, st: FloatArray, qr: FloatArray, qdr: FloatArray, qddr: FloatArray, s: float
) -> None:
    """Feed-forward couple pressures (4,) ``lead`` s ahead into st[S_LAST_PFF:]
    (= RateFormController._p_ff): gravity + inertia + the Coulomb friction guess
    f_j tanh(qd_j / v_eps)."""
    r0 = qr[0]
    r1 = qr[1]
    v0 = qdr[0]
    v1 = qdr[1]
    a0 = qddr[0]
    a1 = qddr[1]
    lead = pr[R_LEAD]
    if lead > 0.0:
        r0 = r0 + lead * (v0 + 0.5 * lead * a0)
        r1 = r1 + lead * (v1 + 0.5 * lead * a1)
        v0 = v0 + lead * a0
        v1 = v1 + lead * a1
    t2 = pr[R_G + 1] * math.cos(r0 + r1)
    t1 = pr[R_G] * math.cos(r0) + t2
    if pr[R_INERTIA] > 0.5:
        c2 = math.cos(r1)
        m_a = pr[R_M]
        m_b = pr[R_M + 1]
        m22 = pr[R_M + 2]
        h0 = pr[R_M + 3]
        m11 = m_a + m_b * c2
        m12 = m22 + h0 * c2
        h = h0 * math.sin(r1)
        t1 = t1 + (m11 * a0 + m12 * a1) + -h * (2.0 * v0 * v1 + v1 * v1)
        t2 = t2 + (m12 * a0 + m22 * a1) + h * v0 * v0
    f0 = pr[R_FRIC]
    f1 = pr[R_FRIC + 1]
    if f0 != 0.0 or f1 != 0.0:
        ve = pr[R_FRIC_V]
        t1 = t1 + f0 * math.tanh(v0 / ve)
        t2 = t2 + f1 * math.tanh(v1 / ve)
    st[S_QFF] = r0
    st[S_QFF + 1] = r1
    pf = pr[R_PFLOOR]
    p0, p1 = _pressures_for_torque(pr, 0, r0, t1, s, pf)
    p2, p3 = _pressures_for_torque(pr, 1, r1, t2, s, pf)
    st[S_LAST_PFF] = p0
    st[S_LAST_PFF + 1] = p1
    st[S_LAST_PFF + 2] = p2
    st[S_LAST_PFF + 3] = p3


@_njit
def _deliver(pr: FloatArray, st: FloatArray, q0: float, q1: float, dt: float) -> None:
    """Feed-forward duties into st[S_U:] that deliver st[S_QUEUE:]
    (= RateFormController._deliver)."""
    if st[S_HAS_V] > 0.5:
        for c in range(4):
            st[S_VOL + c] = st[S_V + c]
    else:
        _volumes(pr, st, q0, q1)
    d0 = pr[R_D0]
    t_q = pr[R_TQ]
    ps = pr[R_PS]
    b = pr[R_CRIT]
    nrt = pr[R_NRT]
    for c in range(4):
        qc = st[S_QUEUE + c]
        if abs(qc) < 50.0:  # Pa: nothing worth a valve pulse
            continue
        # _Pneumatics.full_rates
        pa = st[S_P + c] + P_ATM_K
        if pa < P_ATM_K:
            pa = P_ATM_K
        k = nrt / st[S_VOL + c]
        q_in = pr[R_CV + 2 * c] * ps * _phi(pa / ps, b) if pa < ps else 0.0
        q_out = pr[R_CV + 2 * c + 1] * pa * _phi(P_ATM_K / pa, b)
        fill = k * q_in
        exhaust = k * q_out
        full = fill if qc > 0.0 else exhaust
        full = 1.0 if full < 1.0 else full
        aq = abs(qc)
        s = aq / t_q / full
        s = 1.0 if s > 1.0 else s
        st[S_U + c] = math.copysign(d0 + (1.0 - d0) * s, qc)
        delivered = s * full * dt
        delivered = aq if aq < delivered else delivered
        st[S_QUEUE + c] = qc - math.copysign(delivered, qc)
        if (qc > 0.0 and fill < 1.0) or (qc < 0.0 and exhaust < 1.0):
            st[S_QUEUE + c] = 0.0


@_njit
def _compress(pr: FloatArray, st: FloatArray, qdr0: float, qdr1: float) -> None:
    """Compression increments (= RateFormController._compression): per couple
    k_j n (p + p0) (V - V_prev) / V at the feed-forward point, added to the queue, for the
    joints whose reference has a velocity of its own (qdr_j != 0)."""
    _volumes(pr, st, st[S_QFF], st[S_QFF + 1])
    poly = pr[R_POLY]
    p0 = pr[R_COMPRESS_P0]
    k0 = pr[R_COMPRESS] if qdr0 != 0.0 else 0.0
    k1 = pr[R_COMPRESS + 1] if qdr1 != 0.0 else 0.0
    if st[S_HAS_VC] > 0.5:
        for c in range(4):
            v = st[S_VOL + c]
            k = k0 if c < 2 else k1
            st[S_QUEUE + c] += k * poly * (st[S_P + c] + p0) * (v - st[S_VC_PREV + c]) / v
    for c in range(4):
        st[S_VC_PREV + c] = st[S_VOL + c]
    st[S_HAS_VC] = 1.0


def _rate_tick(
    st: FloatArray,
    pr: FloatArray,
    tab: FloatArray,
    q: FloatArray,
    qd: FloatArray,
    qr: FloatArray,
    qdr: FloatArray,
    qddr: FloatArray,
    meas: FloatArray,
    has_meas: bool,
    dt: float,
    stiffness: float,
    law0: float,
    law1: float,
) -> int:
    """One tick of RateFormController.update on the state ``st`` with parameters ``pr``.

    ``meas`` (4,) are the measured pressures when ``has_meas`` (ignored unless all finite).
    The per-joint feedback law's raw outputs (before ``gain``) are the table lookups of ``tab``
    when tab[T_HAS] is set, else ``law0``/``law1``. The commands (4,) are left in
    st[S_U:S_U + 4]. Returns OK, or BAD_INPUT + ... for a NaN table input (nothing changed:
    the law runs first)."""
    q0 = q[0]
    q1 = q[1]
    if tab[T_HAS] > 0.5:
        law0, bad = _lookup(
            tab, int(tab[T_OFF]), tab[T_KE] * (qr[0] - q0), tab[T_KD] * (qdr[0] - qd[0])
        )
        if bad != 0:
            return BAD_INPUT + bad - 1
        law1, bad = _lookup(
            tab, int(tab[T_OFF + 1]), tab[T_KE + 1] * (qr[1] - q1), tab[T_KD + 1] * (qdr[1] - qd[1])
        )
        if bad != 0:
            return BAD_INPUT + 2 + bad - 1
    if has_meas and math.isfinite(meas[0] + meas[1] + meas[2] + meas[3]):
        for c in range(4):
            st[S_P + c] = meas[c]
    elif st[S_STARTED] > 0.5:
        _predict(pr, st, q0, q1, dt)
    st[S_STARTED] = 1.0
    for c in range(4):
        st[S_U + c] = 0.0
    if pr[R_USE_FF] > 0.5:
        _p_ff(pr, st, qr, qdr, qddr, stiffness)
        if st[S_HAS_PFF] > 0.5:
            for c in range(4):
                st[S_QUEUE + c] += st[S_LAST_PFF + c] - st[S_PFF_PREV + c]
        for c in range(4):
            st[S_PFF_PREV + c] = st[S_LAST_PFF + c]
        st[S_HAS_PFF] = 1.0
        k0 = pr[R_DAMP]
        k1 = pr[R_DAMP + 1]
        if k0 != 0.0 or k1 != 0.0:
            band = pr[R_DAMP_BAND]
            e0 = qdr[0] - qd[0]
            e1 = qdr[1] - qd[1]
            e0 = e0 - band if e0 > band else (e0 + band if e0 < -band else 0.0)
            e1 = e1 - band if e1 > band else (e1 + band if e1 < -band else 0.0)
            if st[S_HAS_ED] > 0.5:
                inc = k0 * (e0 - st[S_ED_PREV])
                st[S_QUEUE] += inc
                st[S_QUEUE + 1] -= inc
                inc = k1 * (e1 - st[S_ED_PREV + 1])
                st[S_QUEUE + 2] += inc
                st[S_QUEUE + 3] -= inc
            st[S_ED_PREV] = e0
            st[S_ED_PREV + 1] = e1
            st[S_HAS_ED] = 1.0
        if pr[R_COMPRESS] != 0.0 or pr[R_COMPRESS + 1] != 0.0:
            _compress(pr, st, qdr[0], qdr[1])
        _deliver(pr, st, q0, q1, dt)
    md = pr[R_MIN_DUTY]
    eb = pr[R_E_BAND]
    v0 = pr[R_GAIN] * law0
    v1 = pr[R_GAIN + 1] * law1
    b0 = pr[R_LAG_BOOST]
    b1 = pr[R_LAG_BOOST + 1]
    if b0 > 0.0 or b1 > 0.0:
        lb = pr[R_LAG_BAND]
        e = qr[0] - q0
        x = abs(e) - lb
        if b0 > 0.0 and x > 0.0 and e * qdr[0] > 0.0:
            v0 = v0 * (1.0 + b0 * x)
        e = qr[1] - q1
        x = abs(e) - lb
        if b1 > 0.0 and x > 0.0 and e * qdr[1] > 0.0:
            v1 = v1 * (1.0 + b1 * x)
    if v0 != 0.0 and abs(qr[0] - q0) > eb:
        av = abs(v0)
        v0 = math.copysign(md + (1.0 - md) * (1.0 if av > 1.0 else av), v0)
    if v1 != 0.0 and abs(qr[1] - q1) > eb:
        av = abs(v1)
        v1 = math.copysign(md + (1.0 - md) * (1.0 if av > 1.0 else av), v1)
    st[S_LAST_UFB] = v0
    st[S_LAST_UFB + 1] = -v0
    st[S_LAST_UFB + 2] = v1
    st[S_LAST_UFB + 3] = -v1
    st[S_U] += v0
    st[S_U + 1] -= v0
    st[S_U + 2] += v1
    st[S_U + 3] -= v1
    for c in range(4):
        x = st[S_U + c]
        if x > 1.0:
            st[S_U + c] = 1.0 if x != math.inf else 0.0
        elif x < -1.0:
            st[S_U + c] = -1.0 if x != -math.inf else 0.0
        elif x != x:
            st[S_U + c] = 0.0
    return OK


RateTick = Callable[
    [
        FloatArray,
        FloatArray,
        FloatArray,
        FloatArray,
        FloatArray,
        FloatArray,
        FloatArray,
        FloatArray,
        FloatArray,
        bool,
        float,
        float,
        float,
        float,
    ],
    int,
]

#: The compiled tick. Compiled (or loaded from numba's cache) when this module is imported,
#: which :class:`~controller.control.rate_form.RateFormController` does when it is built:
#: never inside a tick. The signature is fixed (float64 arrays; state and parameters
#: C-contiguous): other argument types raise TypeError instead of compiling a new version.
#: It keeps the GIL (no ``nogil``): releasing it for ~1 us would let another thread take it and
#: the control loop wait up to the interpreter's switch interval (5 ms) to get it back.
rate_tick = cast(RateTick, numba.njit(_SIG, cache=True)(_rate_tick))
