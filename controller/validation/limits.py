"""What the twin's physics allows for the goals of issue 3, with numbers.

``python -m controller.validation.limits [--json] [--quick] [--seed N] [--patient P]``
(P: ``passive`` or ``moderate``; seed 0 = the nominal twin; default seed 1, as
``pneumarm validate``). Everything here reads the PLANT's own parameters and models (this is
an analysis of the twin, never a controller model):

1. **Steps** (the validate step experiment: shoulder 30 deg up from -60 deg with the elbow at
   30 deg, elbow 30 deg up from 30 deg with the shoulder at -60 deg; full mode also the steps
   back down). Three figures per step:

   * ``bound_s``: a LOWER BOUND on the time to within 1 deg for ANY controller, from the
     kineto-static model and the valves' flow. The arm must end at rest in the 1 deg band, so
     the two couples of the joint must reach a static holding pair (gravity + the patient's
     passive torque; co-contraction free: every antagonist pressure on a grid; the most
     favourable hysteresis state z = +-1 of both couples, the joint's Coulomb friction
     helping, anywhere in the band). Each couple's pressure can change no faster than with its
     valve at full duty: with u = p V^a (a the twin's polytropic volume exponent) the twin's
     chamber law gives du/dt = R T a_in V^(a-1) q_m(p) for the supply valve fully open (ISO
     6358 flow from the regulated supply, no droop, no valve dead time), and likewise for the
     exhaust; bounding V over the path and q_m by its monotonicity in p gives a time that no
     trajectory of the chamber can beat. The bound is the minimum over all start and end
     pairs of the slower couple's time. Its assumptions: the pressures at the settling
     instant are already a holding pair (an arm entering the band still moving, its pressures
     still changing, is not covered: ``bang_bang.settle_kpa`` against ``final_kpa`` shows how
     far from that the achieved run is), and the joint moves between the start and the band
     (no dip below the start, no overshoot past the band before settling);
     ``bound_any_path_s`` drops that assumption (volumes bounded over the whole joint range,
     a much weaker bound). ``bound_twin_start_s``: the same with the start pair fixed to the
     one the twin (and the bang-bang run) starts from.
   * ``bang_bang_s``: an ACHIEVED run on the twin itself: from rest at the start (static
     pressures with the twin's 80 kPa co-contraction), the moving couple's valve at full duty
     until a switch time, the antagonist's valve at full duty pushing the same way until a
     second switch time, then every valve closed (the air held: on/off valves have no other
     "equilibrium duty"); the elbow's (shoulder's) valves stay closed. The switch times are
     searched (PWM-period grid); the figure is the best time to within 1 deg on the TRUE
     angle, staying there until the end of the hold.
   * ``closed_loop_s``: the controller's own time on the validate step (through the measured
     calibration, true angle).

   bound <= achieved always (a test checks it): a bound below the 2.5 s goal means the goal is
   not proven impossible; an achieved run below it means it IS physically reachable.

2. **Tracking and the circle**: the validate shoulder tracking experiment and the 300 mm
   circle at 100 mm/s run with the controller (measured calibration), recording the TRUE couple
   pressures. At the worst-error instant of each run (per joint for the circle): how long the
   joint's two couples had been at full duty in the direction the error asks for (flexion
   supply and extension exhaust at 1 to go up, the reverse to go down), each couple's own
   full-duty time, the pressure rate each couple achieved over the preceding 0.5 s against the
   rate the reference needed (the twin's inverse dynamics + passive torque + joint friction
   along the reference, solved for the couple's pressure with the antagonist at its true
   pressure, hysteresis relaxed, the patient's reflexes left out), and the shares of the
   scored time at full duty.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.control import make_controller
from controller.hardware.interface import HardwareInterface
from controller.hardware.sim import SimHardware
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.plant import layout as lay
from controller.plant.equilibrium import equilibrium_pressures, gravity_torque
from controller.plant.human import passive_torque
from controller.plant.mechanics import dynamics
from controller.plant.muscle import couple_force, couple_volume
from controller.plant.pack import Packed, pack
from controller.plant.params import TwinParams
from controller.plant.patient import patient_preset
from controller.plant.valves import mass_flow
from controller.validation.calibration import CalibratedHardware, SensorCalibration
from controller.validation.experiments import Experiment, experiments, sweep_experiments
from controller.validation.loop import Record, run_reference
from controller.validation.metrics import time_to_target
from controller.validation.run import ValidationConfig, calibrate, profile_for
from controller.validation.sweep import CIRCLE_GOAL_MM, TRACK_GOAL_DEG
from controller.validation.twin import patient_name, run_duties, twin_factory

__all__ = [
    "STEP_GOAL_S",
    "STEP_TOL_DEG",
    "BangBang",
    "ChamberBound",
    "StepBound",
    "bang_bang_step",
    "limits_report",
    "render_limits",
    "saturation_analysis",
    "step_bound",
]

FloatArray = npt.NDArray[np.float64]
D = units.deg

#: The step goal (issue 3): 30 deg steps within 1 deg in <= 2.5 s.
STEP_GOAL_S = 2.5
STEP_TOL_DEG = 1.0
#: Twin start co-contraction (the validation twin's first choice, controller.validation.twin).
BASE_PRESSURE = 0.08e6
PATIENTS = {"passive": "passive", "moderate": "spastic-moderate"}
_SAT = 0.999  # |u| at or above this: the valve at full duty (couple_to_duty clips at 1)
_NGRID = 41  # antagonist pressures on the co-contraction grid
_NINT = 20000  # cells of the flow integrals


# ---------------------------------------------------------------- kineto-static model
def _x(p: FloatArray, c: int, qj: float) -> float:
    return float(p[lay.P_X0 + c] + p[lay.P_XSIGN + c] * p[lay.P_R] * qj)


def _volume(pk: Packed, c: int, qj: float) -> float:
    v, _ = couple_volume(pk.p, pk.tab, c, _x(pk.p, c, qj))
    return float(v)


def _force(pk: Packed, c: int, qj: float, pg: float, z: float, xd: float = 0.0) -> float:
    """The twin's couple force (N) at joint angle qj, gauge pressure pg, Dahl state z."""
    x = _x(pk.p, c, qj)
    _, a = couple_volume(pk.p, pk.tab, c, x)
    return float(couple_force(pk.p, c, x, xd, pg, z, a))


def _supply_gauge(pk: Packed) -> float:
    return float(pk.p[lay.P_PREG] - pk.p[lay.P_PATM])


def _pressure_for(
    pk: Packed, c: int, qj: float, f: float, z: float, xd: float = 0.0
) -> float | None:
    """Smallest gauge pressure in [0, supply] at which couple c pulls at least f (N); 0 when
    f <= its force at 0; None when the supply is not enough (the force is non-decreasing in
    p: bisection)."""
    ps = _supply_gauge(pk)
    if _force(pk, c, qj, 0.0, z, xd) >= f:
        return 0.0
    if _force(pk, c, qj, ps, z, xd) < f:
        return None
    lo, hi = 0.0, ps
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if _force(pk, c, qj, mid, z, xd) >= f:
            hi = mid
        else:
            lo = mid
    return hi


def _pressure_at_most(pk: Packed, c: int, qj: float, f: float, z: float) -> float | None:
    """Largest gauge pressure in [0, supply] at which couple c pulls at most f (N); None when
    even 0 pulls more."""
    ps = _supply_gauge(pk)
    if _force(pk, c, qj, 0.0, z) > f:
        return None
    if _force(pk, c, qj, ps, z) <= f:
        return ps
    lo, hi = 0.0, ps
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        if _force(pk, c, qj, mid, z) <= f:
            lo = mid
        else:
            hi = mid
    return lo


def _static_need(pk: Packed, q: FloatArray, j: int) -> float:
    """Joint torque (N m) the couples must give at rest in pose q: gravity + passive tissue."""
    need = float(gravity_torque(pk, q)[j])
    if pk.p[lay.P_HON] > 0.5:
        need += float(passive_torque(pk.p, j, float(q[j]), 0.0))
    return need


def _holding_interval(
    pk: Packed, q: FloatArray, j: int, p_ant: float
) -> tuple[float, float] | None:
    """The flexion couple's gauge pressures [lo, hi] that hold joint j at rest in q with the
    extension couple at p_ant, allowing the joint's Coulomb friction and any hysteresis state
    of either couple; None when none does."""
    p = pk.p
    cf, ce = 2 * j, 2 * j + 1
    r = float(p[lay.P_R])
    tc = float(p[lay.P_TC + j])
    need = _static_need(pk, q, j)
    qj = float(q[j])
    fe_min = _force(pk, ce, qj, p_ant, 1.0)
    fe_max = _force(pk, ce, qj, p_ant, -1.0)
    f_lo = (need - tc) / r + fe_min
    f_hi = (need + tc) / r + fe_max
    lo = _pressure_for(pk, cf, qj, f_lo, -1.0)
    hi = _pressure_at_most(pk, cf, qj, f_hi, 1.0)
    if lo is None or hi is None or hi < lo:
        return None
    return lo, hi


# ---------------------------------------------------------------- flow-limited times
class ChamberBound:
    """Lower bounds on the time couple c needs to change u = p V^a with one valve at full
    duty, the volume staying in [v_lo, v_hi] (see the module docstring)."""

    def __init__(self, pk: Packed, c: int, v_lo: float, v_hi: float) -> None:
        p = pk.p
        self.a = float(p[lay.P_AVOL])
        rt = float(p[lay.P_RGAS] * p[lay.P_TS])
        kt = math.sqrt(float(p[lay.P_T0] / p[lay.P_TS]))
        patm = float(p[lay.P_PATM])
        ps = float(p[lay.P_PREG])
        blam, m, rho0 = float(p[lay.P_BLAM]), float(p[lay.P_VM]), float(p[lay.P_RHO0])
        ks, ke = 2 * c, 2 * c + 1
        self.v_lo, self.v_hi = v_lo, v_hi
        a = self.a
        # fill: du/dt <= R T a_in v_hi^(a-1) q_in(u / v_hi^a); s = u / v_hi^a in [patm, ps)
        self.sf = np.linspace(patm, ps, _NINT + 1)
        q_in = np.array(
            [
                mass_flow(float(p[lay.P_VC + ks]), float(p[lay.P_VB + ks]), blam, m, ps, s,
                          rho0, kt)
                for s in self.sf
            ]
        )  # fmt: skip
        with np.errstate(divide="ignore"):
            g_in = v_hi / (rt * float(p[lay.P_AIN]) * q_in)
        # integrand increasing in s: left sums are lower bounds
        self.cf = np.concatenate(([0.0], np.cumsum(g_in[:-1] * np.diff(self.sf))))
        # vent: |du/dt| <= R T a_out v_hi^(a-1) q_out(u / v_lo^a); s = u / v_lo^a
        top = ps * (v_hi / v_lo) ** a * 1.01
        self.se = np.linspace(patm, top, _NINT + 1)
        q_out = np.array(
            [
                mass_flow(float(p[lay.P_VC + ke]), float(p[lay.P_VB + ke]), blam, m, s, patm,
                          rho0, kt)
                for s in self.se
            ]
        )  # fmt: skip
        with np.errstate(divide="ignore"):
            g_out = v_lo**a / (rt * float(p[lay.P_AOUT]) * v_hi ** (a - 1.0) * q_out)
        # integrand decreasing in s: right sums are lower bounds
        self.ce = np.concatenate(([0.0], np.cumsum(g_out[1:] * np.diff(self.se))))
        self.patm = patm

    def time(self, p0: float, v0: float, p1: float, v1: float) -> float:
        """Lower bound (s) on going from gauge p0 at volume v0 to gauge p1 at volume v1."""
        u0 = (p0 + self.patm) * v0**self.a
        u1 = (p1 + self.patm) * v1**self.a
        if u1 > u0:
            s, c, scale = self.sf, self.cf, self.v_hi**self.a
        elif u1 < u0:
            s, c, scale = self.se, self.ce, self.v_lo**self.a
            u0, u1 = u1, u0
        else:
            return 0.0
        ds = float(s[1] - s[0])
        k0 = math.ceil((u0 / scale - s[0]) / ds - 1e-9)
        k1 = math.floor((u1 / scale - s[0]) / ds + 1e-9)
        k0 = min(max(k0, 0), s.size - 1)
        k1 = min(max(k1, 0), s.size - 1)
        return float(c[k1] - c[k0]) if k1 > k0 else 0.0


@dataclass(frozen=True, slots=True)
class StepBound:
    """Lower bounds (s) on one step's time to within the band (see the module docstring),
    and the pressures (gauge kPa) of the pair that attains the monotone-path bound."""

    joint: str
    start_deg: float
    target_deg: float
    bound_s: float
    bound_any_path_s: float
    bound_twin_start_s: float
    start_kpa: tuple[float, float]
    end_kpa: tuple[float, float]
    twin_start_kpa: tuple[float, float]
    limiting: str


def _pose(other: float, j: int, qj: float) -> FloatArray:
    return np.array([qj, other] if j == 0 else [other, qj])


def step_bound(
    params: TwinParams,
    patient: str,
    joint: int,
    q_start: FloatArray,
    target: float,
    tol: float = D(STEP_TOL_DEG),
) -> StepBound:
    """Lower bounds on the time to within ``tol`` (rad) of ``target`` (rad) for a step of
    ``joint`` from rest at ``q_start`` (2,) rad, on the twin ``params`` with ``patient`` (a
    twin preset name)."""
    pk = pack(params, patient_preset(patient))
    p = pk.p
    j = joint
    cf, ce = 2 * j, 2 * j + 1
    qa = float(q_start[j])
    other = float(q_start[1 - j])
    band = np.linspace(target - tol, target + tol, 5)
    ps = _supply_gauge(pk)
    grid = np.linspace(0.0, ps, _NGRID)
    qs = np.asarray(q_start, dtype=np.float64)

    start: list[tuple[float, float, float]] = []  # (p_ant, p_flex lo, hi)
    for pe in grid:
        iv = _holding_interval(pk, qs, j, float(pe))
        if iv is not None:
            start.append((float(pe), iv[0], iv[1]))
    twin0 = equilibrium_pressures(pk, qs, BASE_PRESSURE)
    tw = (float(twin0[cf]), float(twin0[ce]))
    end: list[tuple[float, float, float, float]] = []  # (p_ant, lo, hi, band angle)
    for pe in grid:
        for qb in band:
            iv = _holding_interval(pk, _pose(other, j, float(qb)), j, float(pe))
            if iv is not None:
                end.append((float(pe), iv[0], iv[1], float(qb)))
    if not start or not end:
        raise ValueError("no static holding pair at the start or the target")

    lo_q, hi_q = min(qa, target) - tol, max(qa, target) + tol
    results: dict[str, tuple[float, tuple[float, float], tuple[float, float], str]] = {}
    variants = {
        "mono": (lo_q, hi_q, start),
        "any": (float(p[lay.P_QLO + j]), float(p[lay.P_QHI + j]), start),
        "twin": (lo_q, hi_q, [(tw[1], tw[0], tw[0])]),
    }
    for name, (ql, qh, starts) in variants.items():
        vols = {c: sorted((_volume(pk, c, ql), _volume(pk, c, qh))) for c in (cf, ce)}
        ch = {c: ChamberBound(pk, c, vols[c][0], vols[c][1]) for c in (cf, ce)}
        best = (math.inf, (0.0, 0.0), (0.0, 0.0), "")
        vf0, ve0 = _volume(pk, cf, qa), _volume(pk, ce, qa)
        vend = {qb: (_volume(pk, cf, qb), _volume(pk, ce, qb)) for qb in (float(b) for b in band)}
        for pe0, f0lo, f0hi in starts:
            for pe1, f1lo, f1hi, qb in end:
                vf1, ve1 = vend[qb]
                # flexion: the nearest ends of the two intervals (in u = p V^a)
                a = ch[cf].a
                u0lo, u0hi = (f0lo + ch[cf].patm) * vf0**a, (f0hi + ch[cf].patm) * vf0**a
                u1lo, u1hi = (f1lo + ch[cf].patm) * vf1**a, (f1hi + ch[cf].patm) * vf1**a
                if u1lo > u0hi:
                    pf0, pf1 = f0hi, f1lo
                elif u1hi < u0lo:
                    pf0, pf1 = f0lo, f1hi
                else:
                    pf0 = pf1 = math.nan
                tf = 0.0 if math.isnan(pf0) else ch[cf].time(pf0, vf0, pf1, vf1)
                te = ch[ce].time(pe0, ve0, pe1, ve1)
                tmax = max(tf, te)
                if tmax < best[0]:
                    p0 = (f0hi if math.isnan(pf0) else pf0, pe0)
                    p1 = (f0hi if math.isnan(pf1) else pf1, pe1)
                    lim = "flexion couple" if tf >= te else "extension couple"
                    best = (tmax, p0, p1, lim)
        results[name] = best
    mono = results["mono"]
    return StepBound(
        joint="shoulder" if j == 0 else "elbow",
        start_deg=units.to_deg(qa),
        target_deg=units.to_deg(target),
        bound_s=mono[0],
        bound_any_path_s=results["any"][0],
        bound_twin_start_s=results["twin"][0],
        start_kpa=(mono[1][0] / 1e3, mono[1][1] / 1e3),
        end_kpa=(mono[2][0] / 1e3, mono[2][1] / 1e3),
        twin_start_kpa=(tw[0] / 1e3, tw[1] / 1e3),
        limiting=mono[3],
    )


# ---------------------------------------------------------------- achieved open-loop run
@dataclass(frozen=True, slots=True)
class BangBang:
    """The best open-loop bang-bang-then-hold run found: switch times of the moving couple's
    and the antagonist's valve (s after the step), its time to within the band (None: no
    switch time settled), runs tried, and the final true angle (deg) and gauge pressures
    (kPa, flexion / extension)."""

    time_s: float | None
    switch_s: float | None
    antagonist_switch_s: float | None
    runs: int
    final_deg: float | None
    final_kpa: tuple[float, float] | None
    settle_kpa: tuple[float, float] | None = None  # at the instant it entered the band for good


def _bb_run(
    params: TwinParams,
    patient: str,
    q_start: FloatArray,
    joint: int,
    up: bool,
    t_a: float,
    t_b: float,
    hold: float,
    rate_hz: float,
    base_pressure: float = BASE_PRESSURE,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    sim = SimHardware(
        params, patient=patient, seed=params.seed, q0=[float(q_start[0]), float(q_start[1])],
        base_pressure=base_pressure,
    )  # fmt: skip
    sim.configure()
    sim.activate()
    cf, ce = 2 * joint, 2 * joint + 1
    # up: flexion supply (valve 2 cf) and extension exhaust; down: the reverse
    va, vb = (2 * cf, 2 * ce + 1) if up else (2 * cf + 1, 2 * ce)

    def duties(tk: float, duty: FloatArray) -> None:
        duty[va] = 1.0 if tk < t_a - 1e-9 else 0.0
        duty[vb] = 1.0 if tk < t_b - 1e-9 else 0.0

    t, q2, p4 = run_duties(sim, duties, hold, rate_hz)
    q, pr = q2[:, joint], p4[:, [cf, ce]]
    sim.deactivate()
    return t, q, pr


def bang_bang_step(
    params: TwinParams,
    patient: str,
    joint: int,
    q_start: FloatArray,
    target: float,
    hold: float,
    t_max: float = 6.0,
    antagonist: Sequence[float] | None = None,
    tol: float = D(STEP_TOL_DEG),
    rate_hz: float = 200.0,
    base_pressure: float = BASE_PRESSURE,
) -> BangBang:
    """Search the switch times of the bang-bang-then-hold step (module docstring) on the twin.

    The moving valve's switch time is scanned on a 0.1 s grid up to ``t_max`` s, then on the
    PWM-period grid around the settling ones; ``antagonist``: the antagonist valve's switch
    times tried (s; default: 0 = never opened, and open for the whole run)."""
    up = target > float(q_start[joint])
    period = 1.0 / params.gas.pwm_frequency
    ants = list(antagonist) if antagonist is not None else [0.0, hold + 1.0]
    best: tuple[float, float, float, float, tuple[float, float], tuple[float, float]] | None
    best = None
    runs = 0
    for t_b in ants:
        hits: list[float] = []
        k_max = int(t_max / 0.1)
        for k in range(1, k_max + 1):
            t_a = 0.1 * k
            t, q, pr = _bb_run(
                params, patient, q_start, joint, up, t_a, t_b, hold, rate_hz, base_pressure
            )
            runs += 1
            ttt = time_to_target(t, q, target, 0.0, float(t[-1]), tol)
            if ttt is not None:
                hits.append(t_a)
            past = (q[-1] - target) * (1.0 if up else -1.0) > tol
            if past:
                hits.append(t_a)
                break
        cand: set[float] = set()
        for h in hits:
            for i in range(-6, 7):
                ta = round((h + i * period) / period) * period
                if ta > 0.0:
                    cand.add(round(ta, 9))
        for t_a in sorted(cand):
            t, q, pr = _bb_run(
                params, patient, q_start, joint, up, t_a, t_b, hold, rate_hz, base_pressure
            )
            runs += 1
            ttt = time_to_target(t, q, target, 0.0, float(t[-1]), tol)
            if ttt is not None and (best is None or ttt < best[0]):
                ks = min(int(np.searchsorted(t, ttt - 1e-9)), t.size - 1)
                best = (
                    ttt, t_a, t_b, float(q[-1]), (float(pr[-1, 0]), float(pr[-1, 1])),
                    (float(pr[ks, 0]), float(pr[ks, 1])),
                )  # fmt: skip
    if best is None:
        return BangBang(None, None, None, runs, None, None)
    return BangBang(
        time_s=best[0],
        switch_s=best[1],
        antagonist_switch_s=best[2] if best[2] <= hold else None,
        runs=runs,
        final_deg=units.to_deg(best[3]),
        final_kpa=(best[4][0] / 1e3, best[4][1] / 1e3),
        settle_kpa=(best[5][0] / 1e3, best[5][1] / 1e3),
    )


# ---------------------------------------------------------------- closed-loop analysis
def _required_torque(pk: Packed, q: FloatArray, qd: FloatArray, qdd: FloatArray) -> FloatArray:
    """Actuator torques (N m) the twin needs to follow (q, qd, qdd) (N, 2): its inverse
    dynamics plus the passive tissue and the joint friction (reflexes left out)."""
    p = pk.p
    out = np.empty_like(q)
    for k in range(q.shape[0]):
        q0, q1 = float(q[k, 0]), float(q[k, 1])
        v0, v1 = float(qd[k, 0]), float(qd[k, 1])
        a0 = np.array(dynamics(p, q0, q1, v0, v1, 0.0, 0.0))
        c0 = np.array(dynamics(p, q0, q1, v0, v1, 1.0, 0.0)) - a0
        c1 = np.array(dynamics(p, q0, q1, v0, v1, 0.0, 1.0)) - a0
        m = np.linalg.inv(np.column_stack((c0, c1)))  # M from M^-1's columns
        tau = m @ (qdd[k] - a0)
        for j, v in ((0, v0), (1, v1)):
            fr = float(p[lay.P_BJ + j]) * v + float(p[lay.P_TC + j]) * math.tanh(
                v / float(p[lay.P_WS])
            )
            pas = float(passive_torque(p, j, float(q[k, j]), v)) if p[lay.P_HON] > 0.5 else 0.0
            tau[j] += fr + pas
        out[k] = tau
    return out


def _run_back(flags: npt.NDArray[np.bool_], k: int, dt: float) -> float:
    """Length (s) of the run of True ending at index k (0 if flags[k] is False)."""
    n = 0
    while k - n >= 0 and flags[k - n]:
        n += 1
    return n * dt


def saturation_analysis(
    pk: Packed,
    rec: Record,
    pressure: FloatArray,
    joint: int,
    k_worst: int,
    t0: float,
    t1: float,
    window: float = 0.5,
) -> dict[str, Any]:
    """Valve saturation and pressure rates of ``joint`` at tick ``k_worst`` of ``rec``;
    ``pressure`` (N, 4) true gauge Pa; scored interval [t0, t1] s (see the module docstring)."""
    dt = float(rec.t[1] - rec.t[0])
    cf, ce = 2 * joint, 2 * joint + 1
    u = np.clip(rec.u, -1.0, 1.0)
    e = rec.q_ref[:, joint] - rec.q_true[:, joint]
    up = bool(e[k_worst] > 0.0)
    s = 1.0 if up else -1.0
    push = (s * u[:, cf] >= _SAT) & (-s * u[:, ce] >= _SAT)
    full_f = np.abs(u[:, cf]) >= _SAT
    full_e = np.abs(u[:, ce]) >= _SAT
    both = ((u[:, cf] >= _SAT) & (u[:, ce] <= -_SAT)) | ((u[:, cf] <= -_SAT) & (u[:, ce] >= _SAT))
    m = (rec.t >= t0) & (rec.t <= t1)
    ref = rec.reference
    r = float(pk.p[lay.P_R])

    def rates(c: int, flags: npt.NDArray[np.bool_]) -> tuple[float, float | None, float | None]:
        """(window s, achieved and needed pressure rate of couple c, kPa/s) over the couple's
        full-duty stretch before k_worst (the last ``window`` s when shorter than 0.1 s)."""
        span = _run_back(flags, k_worst, dt)
        if span < 0.1:
            span = window
        kw = np.arange(max(0, k_worst - round(span / dt)), k_worst + 1)
        need = _needed(c, kw)
        sp = float(rec.t[kw[-1]] - rec.t[kw[0]])
        if sp <= 0.0:
            return sp, None, None
        got = (float(pressure[kw[-1], c]) - float(pressure[kw[0], c])) / sp / 1e3
        nd = (need[-1] - need[0]) / sp / 1e3
        return sp, round(got, 1), (round(nd, 1) if math.isfinite(nd) else None)

    def _needed(c: int, kw: npt.NDArray[np.intp]) -> FloatArray:
        tau = _required_torque(pk, ref.q[kw], ref.qd[kw], ref.qdd[kw])[:, joint]
        out = np.full(kw.size, math.nan)
        for i, k in enumerate(kw):
            qj = float(ref.q[k, joint])
            xd = r * float(ref.qd[k, joint])
            if c == cf:  # flexion pressure for the torque, extension at its true pressure
                fe = _force(pk, ce, qj, float(pressure[k, ce]), 0.0, -xd)
                pn = _pressure_for(pk, cf, qj, tau[i] / r + fe, 0.0, xd)
            else:
                ff = _force(pk, cf, qj, float(pressure[k, cf]), 0.0, xd)
                pn = _pressure_for(pk, ce, qj, ff - tau[i] / r, 0.0, -xd)
            out[i] = math.nan if pn is None else pn
        return out

    win_f, rate_f, need_rf = rates(cf, full_f)
    win_e, rate_e, need_re = rates(ce, full_e)
    now = np.array([k_worst])
    need_now = (float(_needed(cf, now)[0]), float(_needed(ce, now)[0]))

    def kpa(v: float) -> float | None:
        return None if not math.isfinite(v) else round(v / 1e3, 1)

    return {
        "joint": "shoulder" if joint == 0 else "elbow",
        "t_s": round(float(rec.t[k_worst]), 3),
        "error_deg": round(units.to_deg(float(e[k_worst])), 2),
        "needs": "up (flexion)" if up else "down (extension)",
        "both_full_duty_before_s": round(_run_back(push, k_worst, dt), 3),
        "flexion_full_duty_before_s": round(_run_back(full_f, k_worst, dt), 3),
        "extension_full_duty_before_s": round(_run_back(full_e, k_worst, dt), 3),
        "u": [round(float(u[k_worst, cf]), 3), round(float(u[k_worst, ce]), 3)],
        "pressure_kpa": [kpa(float(pressure[k_worst, cf])), kpa(float(pressure[k_worst, ce]))],
        "needed_kpa": [kpa(need_now[0]), kpa(need_now[1])],
        "flexion_rate_window_s": round(win_f, 3),
        "flexion_rate_kpa_s": rate_f,
        "flexion_needed_rate_kpa_s": need_rf,
        "extension_rate_window_s": round(win_e, 3),
        "extension_rate_kpa_s": rate_e,
        "extension_needed_rate_kpa_s": need_re,
        "share_both_full_duty": round(float(np.mean(both[m])), 3),
        "share_flexion_full_duty": round(float(np.mean(full_f[m])), 3),
        "share_extension_full_duty": round(float(np.mean(full_e[m])), 3),
    }


def _closed_loop(
    cfg: ValidationConfig,
    model: RobotModel,
    exps: list[Experiment],
    cal: SensorCalibration | None,
) -> list[tuple[Experiment, Record, FloatArray]]:
    factory = twin_factory(model, cfg.seed, cfg.patient, cfg.body_mass)
    out = []
    for ex in exps:
        plant = factory(ex.reference.q[0])
        hw: HardwareInterface = plant.hardware
        if cal is not None:
            hw = CalibratedHardware(hw, cal)
        pres = np.full((ex.reference.t.size, 4), math.nan)
        sim = plant.sim

        def on_tick(k: int, t: float, sim: SimHardware = sim, pres: FloatArray = pres) -> None:
            pres[k] = sim.truth().pressure

        ctl = make_controller(cfg.controller, model, profile_for(model, cfg.body_mass))
        try:
            rec = run_reference(
                hw, ctl, ex.reference, cfg.rate_hz, plant.true_angles, on_tick=on_tick
            )
        finally:
            plant.close()
        out.append((ex, rec, pres))
    return out


def _worst_tick(rec: Record, model: RobotModel, kind: str, joint: int) -> tuple[int, float]:
    w = rec.reference.windows[0]
    m = (rec.t >= w.t0) & (rec.t <= w.t1)
    idx = np.nonzero(m)[0]
    if kind == "cartesian":
        assert rec.reference.p is not None
        q = rec.q_true[idx]
        x = model.l1 * np.cos(q[:, 0]) + model.l2 * np.cos(q[:, 0] + q[:, 1])
        y = model.l1 * np.sin(q[:, 0]) + model.l2 * np.sin(q[:, 0] + q[:, 1])
        d = np.hypot(x - rec.reference.p[idx, 0], y - rec.reference.p[idx, 1])
        i = int(np.argmax(d))
        return int(idx[i]), units.to_mm(float(d[i]))
    e = np.abs(rec.q_ref[idx, joint] - rec.q_true[idx, joint])
    i = int(np.argmax(e))
    return int(idx[i]), units.to_deg(float(e[i]))


# ---------------------------------------------------------------- the report
def _r(v: float | None, nd: int = 2) -> float | None:
    return None if v is None or not math.isfinite(v) else round(float(v), nd)


def limits_report(
    seed: int | None = 1,
    patient: str = "passive",
    quick: bool = False,
    controller: str = "fuzzy-pd",
    model: RobotModel | None = None,
) -> dict[str, Any]:
    """The whole analysis as a JSON-able dict (``seed`` None: the nominal twin; ``patient``:
    passive or moderate; ``quick``: up steps only, the quick validate tracking run and a
    quarter of the circle)."""
    if patient not in PATIENTS:
        raise ValueError(f"patient must be one of {sorted(PATIENTS)}, got {patient!r}")
    wall0 = time.perf_counter()
    model = model or default_robot()
    params = TwinParams.nominal(model) if seed is None else TwinParams.sample(seed, model)
    preset = patient_name(PATIENTS[patient], 80.0)
    cfg = ValidationConfig(controller=controller, patient=PATIENTS[patient], seed=seed,
                           quick=quick)  # fmt: skip
    rate = cfg.rate_hz
    hold = 5.0 if quick else 8.0

    cal, _ = calibrate(cfg, twin_factory(model, seed, cfg.patient, cfg.body_mass), model)
    all_exps = experiments(model, rate, quick=quick)
    step_exps = [ex for ex in all_exps if ex.key in ("step_shoulder", "step_elbow")]
    step_exps = [ex for ex in step_exps if ex.amplitude_deg == 30.0]
    track_exps = [ex for ex in all_exps if ex.key == "track_shoulder"]
    circle = sweep_experiments(model, rate, speeds=(0.10,), periods=(), quick=quick)
    if not quick:
        track_exps += [
            ex
            for ex in sweep_experiments(model, rate, speeds=(), periods=(30.0,))
            if ex.key.startswith("sweep_track_shoulder")
        ]
    runs = _closed_loop(cfg, model, step_exps + track_exps + circle, cal)
    pk = pack(params, patient_preset(preset))

    steps: list[dict[str, Any]] = []
    for ex, rec, _ in runs:
        if ex.kind != "step":
            continue
        for w in rec.reference.windows:
            q0 = rec.reference.q[0].copy()
            q0[w.joint] = w.start
            b = step_bound(params, preset, w.joint, q0, w.target)
            ants: list[float] | None = None
            if not quick and w.target < w.start:
                ants = [0.0, *[0.25 * i for i in range(1, 21)], hold + 1.0]
            bb = bang_bang_step(params, preset, w.joint, q0, w.target, hold, antagonist=ants)
            cl = time_to_target(rec.t, rec.q_true[:, w.joint], w.target, w.t0, w.t1,
                                D(STEP_TOL_DEG))  # fmt: skip
            row = asdict(b)
            row.update(
                direction="up" if w.target > w.start else "down",
                bang_bang=asdict(bb),
                bang_bang_s=bb.time_s,
                closed_loop_s=cl,
                goal_s=STEP_GOAL_S,
                bound_over_goal=b.bound_s > STEP_GOAL_S,
                achieved_meets_goal=bb.time_s is not None and bb.time_s <= STEP_GOAL_S,
            )
            steps.append(row)

    tracking: list[dict[str, Any]] = []
    for ex, rec, pres in runs:
        if ex.kind == "step":
            continue
        w = rec.reference.windows[0]
        joints = (0, 1) if ex.kind == "cartesian" else (ex.reference.windows[0].joint,)
        k, err = _worst_tick(rec, model, ex.kind, joints[0])
        entry: dict[str, Any] = {
            "run": ex.reference.name,
            "detail": ex.detail,
            "kind": ex.kind,
            "max_error": round(err, 2),
            "unit": "mm" if ex.kind == "cartesian" else "deg",
            "goal": CIRCLE_GOAL_MM if ex.kind == "cartesian" else TRACK_GOAL_DEG,
            "at_worst": [saturation_analysis(pk, rec, pres, j, k, w.t0, w.t1) for j in joints],
        }
        tracking.append(entry)
    return {
        "controller": controller,
        "patient": preset,
        "seed": seed,
        "quick": quick,
        "supply_kpa": round(params.gas.supply_pressure / 1e3, 1),
        "steps": steps,
        "tracking": tracking,
        "wall_s": round(time.perf_counter() - wall0, 1),
    }


def _f(v: Any, fmt: str = "{:.2f}") -> str:
    return "-" if v is None else fmt.format(v)


def render_limits(rep: dict[str, Any]) -> str:
    """Plain-text tables of :func:`limits_report`."""
    seed = rep["seed"] if rep["seed"] is not None else "nominal"
    lines = [
        f"physical limits: twin seed {seed}, patient {rep['patient']}, supply "
        f"{rep['supply_kpa']:g} kPa, controller {rep['controller']}; TRUE angle",
        "",
        f"30 deg steps, time to within {STEP_TOL_DEG:g} deg (goal <= {STEP_GOAL_S:g} s):",
        "  joint     dir   bound s  (any path, twin start)  bang-bang s (switch)   "
        "closed loop s  verdict",
    ]
    for s in rep["steps"]:
        bb = s["bang_bang"]
        sw = "-" if bb["switch_s"] is None else f"{bb['switch_s']:.2f}"
        if s["bound_over_goal"]:
            verdict = "impossible (bound > goal)"
        elif s["achieved_meets_goal"]:
            verdict = "reachable (achieved <= goal)"
        else:
            verdict = "not proven impossible"
        lines.append(
            f"  {s['joint']:8s}  {s['direction']:4s}  {s['bound_s']:7.2f}  "
            f"({s['bound_any_path_s']:.2f}, {s['bound_twin_start_s']:.2f})"
            f"{'':10s}{_f(s['bang_bang_s']):>6s} ({sw})"
            f"{'':8s}{_f(s['closed_loop_s']):>6s}  {verdict}"
        )
        lines.append(
            f"            bound's pair (flexion, extension kPa): "
            f"{s['start_kpa'][0]:.0f}, {s['start_kpa'][1]:.0f} -> "
            f"{s['end_kpa'][0]:.0f}, {s['end_kpa'][1]:.0f}; limited by the {s['limiting']}"
        )
        if bb["time_s"] is not None:
            ant = bb["antagonist_switch_s"]
            how = "never opened" if ant == 0.0 else "open to the end"
            if ant is not None and ant > 0.0:
                how = f"open to {ant:.2f} s"
            lines.append(
                f"            bang-bang: antagonist valve {how}"
                f", {bb['runs']} runs; at settling {bb['settle_kpa'][0]:.0f}, "
                f"{bb['settle_kpa'][1]:.0f} kPa, final {bb['final_kpa'][0]:.0f}, "
                f"{bb['final_kpa'][1]:.0f} kPa at {bb['final_deg']:.2f} deg"
            )
    lines += ["", "tracking / circle, at the worst-error instant (true pressures, analysis only):"]
    for tr in rep["tracking"]:
        lines.append(
            f"  {tr['run']}: max error {tr['max_error']:.2f} {tr['unit']} "
            f"(goal <= {tr['goal']:g} {tr['unit']}) - {tr['detail']}"
        )
        for a in tr["at_worst"]:
            lines.append(
                f"    {a['joint']}: t = {a['t_s']:.2f} s, error {a['error_deg']:+.2f} deg, needs "
                f"{a['needs']}; both couples at full duty that way for "
                f"{a['both_full_duty_before_s']:.2f} s before (flexion "
                f"{a['flexion_full_duty_before_s']:.2f} s, extension "
                f"{a['extension_full_duty_before_s']:.2f} s), u = {a['u']}"
            )
            lines.append(
                f"      pressures (flex, ext) {a['pressure_kpa']} kPa, the reference needs "
                f"{a['needed_kpa']} kPa (None: more than the supply); rate flexion "
                f"{_f(a['flexion_rate_kpa_s'], '{:.1f}')} kPa/s (needed "
                f"{_f(a['flexion_needed_rate_kpa_s'], '{:.1f}')}) over "
                f"{a['flexion_rate_window_s']:.2f} s, extension "
                f"{_f(a['extension_rate_kpa_s'], '{:.1f}')} (needed "
                f"{_f(a['extension_needed_rate_kpa_s'], '{:.1f}')}) over "
                f"{a['extension_rate_window_s']:.2f} s"
            )
            lines.append(
                f"      share of the run at full duty: both {a['share_both_full_duty']:.2f}, "
                f"flexion {a['share_flexion_full_duty']:.2f}, extension "
                f"{a['share_extension_full_duty']:.2f}"
            )
    lines += ["", f"{rep['wall_s']:.1f} s wall"]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m controller.validation.limits")
    ap.add_argument("--seed", type=int, default=1, help="0 = the nominal twin")
    ap.add_argument("--patient", choices=sorted(PATIENTS), default="passive")
    ap.add_argument("--controller", default="fuzzy-pd")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args(argv)
    rep = limits_report(None if a.seed == 0 else a.seed, a.patient, a.quick, a.controller)
    print(json.dumps(rep, indent=2) if a.json else render_limits(rep))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
