"""Packing :class:`TwinParams` + :class:`PatientParams` into the kernels' flat arrays, and the
initial state.

Belt preload: the two contractions of a joint add to a constant, and at each end of the
machine range the stretched muscle sits at ``contraction_at_limit`` (plant-model section 1:
"at one end of travel one muscle is at about zero contraction"): flexion couple
x = x_lim + r (q - q_min), extension couple x = x_lim + r (q_max - q).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.model.anthropometrics import ArmSegments
from controller.plant import layout as lay
from controller.plant.geometry import build_table
from controller.plant.mechanics import LinkProperties, link_properties, patient_arm
from controller.plant.params import TwinParams
from controller.plant.patient import PatientParams

__all__ = ["Packed", "contraction", "initial_state", "pack"]

Arr = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Packed:
    """The kernels' constant inputs: parameters ``p`` (layout P_*), lobe tables ``tab``
    (row 2c: V of couple c's muscle, 2c+1: A_g), history length ``nbuf``."""

    p: Arr
    tab: Arr
    nbuf: int
    links: LinkProperties
    arm: ArmSegments | None


def contraction(params: TwinParams, c: int, q_joint: float) -> float:
    """Contraction (m) of couple c's muscles at its joint angle q_joint (rad)."""
    j = params.robot.joints[c // 2]
    r = params.robot.pulley_radius
    x_lim = params.couples[c].contraction_at_limit
    if c % 2 == 0:
        return x_lim + r * (q_joint - j.lower)
    return x_lim + r * (j.upper - q_joint)


def pack(params: TwinParams, patient: PatientParams) -> Packed:
    """Flatten everything the kernels need (validated, SI) into arrays."""
    p = np.zeros(lay.P_SIZE)
    rb, mech, gas, se = params.robot, params.mech, params.gas, params.sensors
    arm = patient_arm(patient.body_mass, rb.l1, params.forearm_length, params.anthropometric_table)
    links = link_properties(mech, arm)
    h = params.substep
    p[lay.P_H] = h
    p[lay.P_L1], p[lay.P_L2] = mech.l1, mech.l2
    p[lay.P_MA], p[lay.P_LCA], p[lay.P_IA] = links.m_a, links.lc_a, links.i_a
    p[lay.P_MB], p[lay.P_LCB], p[lay.P_IB] = links.m_b, links.lc_b, links.i_b
    p[lay.P_G] = mech.g
    for i in range(2):
        p[lay.P_BJ + i] = mech.joint_viscous[i]
        p[lay.P_TC + i] = mech.joint_coulomb[i]
        p[lay.P_QLO + i] = mech.stop_lower[i]
        p[lay.P_QHI + i] = mech.stop_upper[i]
    p[lay.P_WS] = mech.coulomb_rate
    p[lay.P_KSTOP], p[lay.P_CSTOP] = mech.stop_stiffness, mech.stop_damping
    r = rb.pulley_radius
    p[lay.P_R] = r
    p[lay.P_NMC] = rb.muscles_per_couple

    tables = []
    for c, cp in enumerate(params.couples):
        t = build_table(cp.segment_length, cp.ring_radius, cp.segments, cp.min_contraction)
        tables.append(t)
        sign = 1.0 if c % 2 == 0 else -1.0
        p[lay.P_XSIGN + c] = sign
        p[lay.P_X0 + c] = contraction(params, c, 0.0)
        p[lay.P_ETA + c] = cp.efficiency
        p[lay.P_PTH + c] = cp.threshold_pressure
        p[lay.P_PMAX + c] = cp.elastic_pressure_max
        p[lay.P_PEXP + c] = cp.bladder_exponent
        p[lay.P_XMAX + c] = cp.max_contraction
        p[lay.P_MUH + c] = cp.hysteresis
        p[lay.P_DELTA + c] = cp.presliding
        p[lay.P_CV + c] = cp.viscous
        p[lay.P_KF + c] = cp.fibre_stiffness
        p[lay.P_VDEAD + c] = cp.dead_volume
        p[lay.P_XMIN + c] = cp.min_contraction
        p[lay.P_TX0 + c] = t.x0
        p[lay.P_TDX + c] = t.dx
        p[lay.P_TN + c] = len(t.volume)
    n_tab = max(len(t.volume) for t in tables)
    tab = np.zeros((8, n_tab))
    for c, t in enumerate(tables):
        tab[2 * c, : len(t.volume)] = t.volume
        tab[2 * c + 1, : len(t.area)] = t.area

    period = 1.0 / gas.pwm_frequency
    for k, v in enumerate(params.valves):
        p[lay.P_VC + k] = v.conductance
        p[lay.P_VB + k] = v.critical_ratio
        p[lay.P_TON + k] = v.on_dead
        p[lay.P_TOFF + k] = v.off_dead
        p[lay.P_TSTR + k] = v.stroke
        p[lay.P_VPH + k] = 0.0  # all PWM channels start together (one DAQ counter clock)
    p[lay.P_BLAM] = gas.laminar_ratio
    p[lay.P_VM] = gas.subsonic_exponent
    p[lay.P_TPWM] = period
    p[lay.P_LATCH] = 1.0 if gas.pwm_latched else 0.0
    p[lay.P_RGAS] = gas.gas_constant
    p[lay.P_TS] = gas.temperature
    p[lay.P_PATM] = gas.atmosphere
    p[lay.P_RHO0] = gas.ref_density
    p[lay.P_T0] = gas.ref_temperature
    p[lay.P_AIN], p[lay.P_AOUT], p[lay.P_AVOL] = gas.alpha_in, gas.alpha_out, gas.alpha_volume
    p[lay.P_PREG] = gas.atmosphere + gas.supply_pressure
    p[lay.P_DROOP] = gas.droop
    p[lay.P_TAUS] = gas.supply_time_constant
    p[lay.P_TAUL] = gas.loss_time_constant

    _pack_patient(p, patient, h)

    p[lay.P_ARC] = se.arc
    p[lay.P_VREF] = se.pot_supply
    for j, lim in enumerate(rb.joints):
        p[lay.P_QMID + j] = 0.5 * (lim.lower + lim.upper)
        p[lay.P_MOUNT + j] = se.mount_offset[j]
        curve = se.linearity[j]
        for k in range(4):
            p[lay.P_LINA + 4 * j + k] = curve.amplitudes[k]
            p[lay.P_LINP + 4 * j + k] = curve.phases[k]
        p[lay.P_LINC + 2 * j] = curve.c0
        p[lay.P_LINC + 2 * j + 1] = curve.c1
    p[lay.P_LOAD] = se.pot_resistance / se.input_resistance
    p[lay.P_ADCLO] = -se.adc_range
    p[lay.P_LSB] = se.lsb
    p[lay.P_NCODE] = 2.0**se.adc_bits
    p[lay.P_NOISE] = se.noise_lsb * se.lsb
    p[lay.P_DELAY] = se.delay
    p[lay.P_PFS] = se.pressure_full_scale
    for c in range(5):
        p[lay.P_POFF + c] = se.pressure_offset[c]
    p[lay.P_PNOISE] = se.pressure_noise

    span = max(se.delay, patient.reflex_delay if patient.present else 0.0)
    nbuf = 2 * math.ceil(span / h) + 16
    return Packed(p=p, tab=tab, nbuf=nbuf, links=links, arm=arm)


def _pack_patient(p: Arr, pt: PatientParams, h: float) -> None:
    p[lay.P_HON] = 1.0 if pt.present else 0.0
    p[lay.P_TAUA] = pt.activation_time
    p[lay.P_NRD] = round(pt.reflex_delay / h)
    for i, pj in enumerate(pt.passive):
        p[lay.P_K0 + i] = pj.k0
        p[lay.P_QREST + i] = pj.q_rest
        p[lay.P_BH + i] = pj.damping
        p[lay.P_TE + i] = pj.end_torque
        p[lay.P_QALO + i] = pj.q_lo
        p[lay.P_QAHI + i] = pj.q_hi
        p[lay.P_WEND + i] = pj.end_width
    for g, rg in enumerate(pt.reflex):
        p[lay.P_RON + g] = 1.0 if rg.on else 0.0
        p[lay.P_GV + g] = rg.gain_velocity
        p[lay.P_VTH + g] = rg.threshold_velocity
        p[lay.P_GP + g] = rg.gain_position
        p[lay.P_LAM0 + g] = rg.threshold_stretch
        p[lay.P_MU + g] = rg.threshold_slope
        p[lay.P_TMAX + g] = rg.torque_max
    vo = pt.voluntary
    p[lay.P_VON] = 1.0 if vo.on else 0.0
    for j in range(2):
        p[lay.P_KH + j] = vo.stiffness[j]
        p[lay.P_DH + j] = vo.damping[j]
        p[lay.P_TVMAX + j] = vo.torque_max[j]
        p[lay.P_TRA + j] = pt.tremor.amplitude[j]
        p[lay.P_TRF + j] = pt.tremor.frequency[j]
        p[lay.P_TRPH + j] = pt.tremor.phase[j]


def initial_state(
    packed: Packed, q: Arr, qd: Arr, pressure_gauge: Arr, t0: float = 0.0
) -> tuple[Arr, Arr]:
    """(state S, history ring buffer) at rest in pose q (rad) with rates qd (rad/s) and couple
    gauge pressures (Pa); valves closed, hysteresis and reflexes relaxed."""
    p = packed.p
    st = np.zeros(lay.S_SIZE)
    st[lay.S_T] = t0
    st[lay.S_Q : lay.S_Q + 2] = q
    st[lay.S_QD : lay.S_QD + 2] = qd
    st[lay.S_P : lay.S_P + 4] = np.asarray(pressure_gauge, dtype=np.float64) + p[lay.P_PATM]
    st[lay.S_PS] = p[lay.P_PREG]
    period = p[lay.P_TPWM]
    for k in range(8):
        ph = p[lay.P_VPH + k]
        st[lay.S_TPER + k] = ph + math.ceil((t0 - ph) / period - 1e-12) * period
    st[lay.S_TDRV : lay.S_TDRV + 8] = math.inf
    st[lay.S_TFALL : lay.S_TFALL + 8] = math.inf
    nb = packed.nbuf
    buf = np.zeros((lay.B_ROWS, nb))
    h = p[lay.P_H]
    buf[lay.B_T] = t0 - h * (nb - 1 - np.arange(nb))
    buf[lay.B_Q] = q[0]
    buf[lay.B_Q + 1] = q[1]
    st[lay.S_BIDX] = nb - 1
    return st, buf
