"""Rate form for hardware WITHOUT pressure sensors: the valve duty is the pressure rate.

A valve duty sets the RATE of a couple's pressure, so a law that drives the valves with a PD of
the position error acts on the joint torque like a PI: no separate integrator is needed (the
paper's controller is the P-only case). Without pressure sensors, an absolute pressure estimate
(:class:`~controller.control.pressure.PressureObserver`) drifts with every valve-model error,
and a torque cascade built on it inherits that drift as a torque error; the rate form uses the
model only for INCREMENTS:

    p_ff(t) = ApproxMuscleModel.pressures(q_ref(t + lead), tau_ff(t + lead), stiffness)
    tau_ff  = G(q) + M(q) qdd + C(q, qd) qd + tau_c tanh(qd / v_eps)   (at the lead point)
    Q      += p_ff(t) - p_ff(t - dt)          pressure still to be delivered per couple, Pa
    Q      += k_j n (p + p0) (V(t) - V(t - dt)) / V(t)   compression, V at the lead point
    u_ff    = valve-model inverse of Q / t_q  (flow at the estimated pressure), Q -= delivered
    u_fb    = +-g F(k_e e, k_d e_dot)          flexion +, extension - (the paper's mirror)
    u       = clip(u_ff + dead-zone-compensated u_fb)

A wrong valve or muscle model changes how much of an increment arrives, never accumulates:
the position feedback integrates whatever is missing. The pressure estimate only sets the
flow-inversion gain (and is clipped to [0, supply]).

For raw steps (the reference at rest, far away) an approach phase takes the joint's valves
first: both couples at full duty towards the target, handed over to the feedback law ahead of
it by the estimated closing speed (``approach``, :meth:`RateFormController._approach_phase`).

The compression term (``compress`` = k per joint, default 0 = off; ``compress_p0`` = p0, Pa):
a muscle that the reference lengthens loses volume and its air is compressed (n = the guessed
polytropic exponent, p the estimated gauge pressure, V the controller's own couple volume model
at the feed-forward point), so the valve must vent that on top of the feed-forward's own
decrease (and fill a shortening one). Only for a joint whose reference has a velocity of its
own (qd_ref != 0): a reference that follows the arm (the ROM assessment's) or jumps (a raw
step) gets none, or the term would turn the arm's own motion into pressure and run away.
p0 = 0 weights it by the GAUGE pressure (a nearly empty
muscle is limp and is barely compressed); p0 = p_atm is the textbook isentropic term, which
over-vented the slow descents to the rest pose on the twin.

The lag boost (``lag_boost`` = b per joint, 1/rad, default 0 = off; ``lag_boost_band`` = e_b,
rad): while the joint LAGS its reference (the error e = q_ref - q has the sign of qd_ref) by
more than e_b, the feedback is scaled by 1 + b (|e| - e_b) (before the dead-zone
compensation and the clip): the valves open fully sooner when the error grows behind a moving
reference, not when the arm is ahead of it or at rest.

The last term is a Coulomb friction / hysteresis guess (``friction`` = tau_c per joint, N m,
default 0; ``friction_v`` = v_eps, rad/s): it follows the reference's velocity ``lead`` s ahead,
so a reversal of the reference queues a pressure step of 2 tau_c through the same increment
path, pre-loading the friction before the arm has to move the other way.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput, Controller, clip_commands
from controller.control.feedforward import Feedforward
from controller.control.muscle_model import ApproxMuscleModel
from controller.control.pressure import (
    P_ATM,
    R_AIR,
    RHO0,
    PneumaticGuess,
    PressureObserver,
    _Pneumatics,
)
from controller.fuzzy.compiled import CompiledFuzzy
from controller.fuzzy.errors import FuzzyInputError
from controller.model.params import RobotModel
from controller.model.patient import PatientProfile

__all__ = ["RateFormController", "RateLaw", "TableLaw"]

FloatArray = npt.NDArray[np.float64]
JointLaw = Callable[[int, float, float], float]


def _f64(a: npt.ArrayLike) -> FloatArray:
    """``a`` as a float64 array (the kernel's argument type)."""
    return np.asarray(a, dtype=np.float64)


def _dead(x: float, band: float) -> float:
    """x with a dead zone of half-width ``band`` (continuous: x - band above it)."""
    if x > band:
        return x - band
    if x < -band:
        return x + band
    return 0.0


class RateLaw:
    """A whole-tick feedback law for the rate form: ``__call__(inp) -> (2,)`` joint commands
    in [-1, 1] (flexion couple +v, extension couple -v); ``reset()`` forgets its state."""

    def reset(self) -> None:  # pragma: no cover - interface
        raise NotImplementedError

    def __call__(self, inp: ControlInput) -> FloatArray:  # pragma: no cover - interface
        raise NotImplementedError


class TableLaw:
    """Per-joint feedback ``v_j = F_j(k_e[j] e, k_d[j] e_dot)`` with ``F_j`` output 0 of a
    two-input compiled fuzzy table (one per joint): a per-joint law ``law(j, e, e_dot)`` that
    the rate kernel looks up itself (no Python call per joint and tick)."""

    def __init__(
        self,
        tables: tuple[CompiledFuzzy, CompiledFuzzy],
        k_e: tuple[float, float],
        k_d: tuple[float, float],
    ) -> None:
        for j, c in enumerate(tables):
            if len(c.input_names) != 2:
                raise ValueError(
                    f"a table law needs two inputs (error, error rate); table {j} has "
                    f"{len(c.input_names)}"
                )
        self.tables = tables
        self.k_e = (float(k_e[0]), float(k_e[1]))
        self.k_d = (float(k_d[0]), float(k_d[1]))
        self._f = (tables[0].scalar(0), tables[1].scalar(0))

    @classmethod
    def from_rule_file(
        cls, rule_file: str | Path, k_e: tuple[float, float], k_d: tuple[float, float]
    ) -> TableLaw:
        """The shoulder and elbow systems of a two-input rule file (compiled tables)."""
        from controller.fuzzy.config import load_compiled

        systems = load_compiled(rule_file)
        for joint in ("shoulder", "elbow"):
            if joint not in systems:
                raise ValueError(f"rule file {rule_file!s} has no system for the {joint}")
        return cls((systems["shoulder"], systems["elbow"]), k_e, k_d)

    def __call__(self, j: int, e: float, e_dot: float) -> float:
        return self._f[j](self.k_e[j] * e, self.k_d[j] * e_dot)

    def nan_error(self, j: int, which: int) -> FuzzyInputError:
        """The error the table's own lookup raises for a NaN input (0 error, 1 error rate)."""
        return FuzzyInputError(f"input {self.tables[j].input_names[which]!r} is NaN")


class RateFormController(Controller):
    """Position feedback on the valve duty + pressure-increment feed-forward.

    ``law(j, e, e_dot) -> v`` in [-1, 1] is the per-joint feedback (the flexion couple gets
    +v, the extension couple -v), or a :class:`RateLaw` that sees the whole tick. ``gain``
    (per joint) scales it; ``min_duty`` is the duty at which a valve starts to pass air
    (dead-zone compensation of the feedback, applied only when |e| > ``e_deadband`` rad so the
    valves rest at the target).
    """

    name = "rate-form"

    def __init__(
        self,
        model: RobotModel,
        law: JointLaw | RateLaw,
        profile: PatientProfile | None = None,
        *,
        gain: tuple[float, float] = (1.0, 1.0),
        feedforward: bool = True,
        inertia_ff: bool = True,
        lead: float = 0.3,
        t_q: float = 0.05,
        p_floor: float = 0.01e6,
        min_duty: float = 0.05,
        e_deadband: float = math.radians(0.15),
        guess: PneumaticGuess | None = None,
        muscle_gamma: float = 1.0,
        muscle_k_el: float = 1.5,
        damping: tuple[float, float] = (0.0, 0.0),
        damping_band: float = 0.0,
        friction: tuple[float, float] = (0.0, 0.0),
        friction_v: float = 0.01,
        approach: tuple[float, float] = (0.0, 0.0),
        approach_exit: float = math.radians(1.0),
        approach_brake: float = 0.15,
        approach_hold: tuple[bool, bool] = (False, False),
        compress: tuple[float, float] = (0.0, 0.0),
        compress_p0: float = 0.0,
        lag_boost: tuple[float, float] = (0.0, 0.0),
        lag_boost_band: float = math.radians(1.0),
        kernel: bool = True,
    ) -> None:
        if len(damping) != 2 or not all(math.isfinite(d) and d >= 0.0 for d in damping):
            raise ValueError(f"damping must be two finite numbers >= 0 Pa s/rad, got {damping}")
        if len(friction) != 2 or not all(math.isfinite(f) and f >= 0.0 for f in friction):
            raise ValueError(f"friction must be two finite torques >= 0 N m, got {friction}")
        if not (math.isfinite(friction_v) and 1e-4 <= friction_v <= 1.0):
            raise ValueError(f"friction_v must be a rate in [1e-4, 1] rad/s, got {friction_v!r}")
        if len(approach) != 2 or not all(math.isfinite(a) and a >= 0.0 for a in approach):
            raise ValueError(f"approach must be two finite errors >= 0 rad, got {approach}")
        for name, v, lo, hi in (
            ("approach_exit", approach_exit, 0.0, 0.5),
            ("approach_brake", approach_brake, 0.0, 2.0),
            ("lead", lead, 0.0, 2.0),
            ("t_q", t_q, 1e-3, 2.0),
            ("min_duty", min_duty, 0.0, 0.5),
            ("e_deadband", e_deadband, 0.0, 0.2),
            ("compress_p0", compress_p0, 0.0, P_ATM),
            ("lag_boost_band", lag_boost_band, 0.0, 0.5),
        ):
            if not (math.isfinite(v) and lo <= v <= hi):
                raise ValueError(f"{name} must be in [{lo}, {hi}], got {v!r}")
        # the tick's state, in the layout of controller.control.rate_kernel (the attributes
        # queue, _u, _started, _p_ff_prev, _ed_prev, last_p_ff, last_u_fb are views of it)
        from controller.control import rate_kernel as rk

        self._st = np.zeros(rk.N_STATE)
        self._bind_state()
        self._no_meas = np.zeros(4)
        self._no_table = rk.NO_TABLE
        self._tick: rk.RateTick | None = rk.rate_tick if kernel else None
        self.model = model
        self.law = law
        self.gain = gain
        self.use_ff = feedforward
        self.ff = Feedforward(model, profile, inertia=inertia_ff)
        self.muscles = ApproxMuscleModel.from_robot(model, gamma=muscle_gamma, k_el=muscle_k_el)
        g = guess or PneumaticGuess(supply=model.max_pressure)
        self._pn = _Pneumatics(model, g)
        self.observer = PressureObserver(model, g)
        self.lead = lead
        self.t_q = t_q
        self.p_floor = p_floor
        self.min_duty = min_duty
        self.e_deadband = e_deadband
        if not (math.isfinite(damping_band) and damping_band >= 0.0):
            raise ValueError(f"damping_band must be a rate >= 0 rad/s, got {damping_band!r}")
        self.damping = (float(damping[0]), float(damping[1]))
        self.damping_band = float(damping_band)
        self.friction = (float(friction[0]), float(friction[1]))
        self.friction_v = float(friction_v)
        self.approach = (float(approach[0]), float(approach[1]))
        self.approach_exit = float(approach_exit)
        self.approach_brake = float(approach_brake)
        if len(approach_hold) != 2 or not all(isinstance(h, bool) for h in approach_hold):
            raise ValueError(f"approach_hold must be two booleans, got {approach_hold!r}")
        self.approach_hold = (approach_hold[0], approach_hold[1])
        if len(compress) != 2 or not all(math.isfinite(k) and 0.0 <= k <= 3.0 for k in compress):
            raise ValueError(f"compress must be two gains in [0, 3], got {compress}")
        self.compress = (float(compress[0]), float(compress[1]))
        self.compress_p0 = float(compress_p0)
        if len(lag_boost) != 2 or not all(math.isfinite(b) and 0.0 <= b <= 1e4 for b in lag_boost):
            raise ValueError(f"lag_boost must be two gains in [0, 1e4] 1/rad, got {lag_boost}")
        self.lag_boost = (float(lag_boost[0]), float(lag_boost[1]))
        self.lag_boost_band = float(lag_boost_band)
        # off (approach 0 on both joints): the tick paths skip the approach entirely
        self._approach_on = max(self.approach) > 0.0
        self._approaching = [False, False]
        # after a hand-over, until the joint's velocity error is inside the damping band:
        # the damping's memory follows the arm (no increments), see _approach_phase
        self._damping_hold = [False, False]
        self._prepare_fast()

    # ------------------------------------------------------------------ state (views of _st)
    #: attributes that the kernel's parameter vector is packed from: setting one repacks it
    _PACKED = frozenset(
        {
            "model",
            "law",
            "gain",
            "use_ff",
            "ff",
            "muscles",
            "_pn",
            "lead",
            "t_q",
            "p_floor",
            "min_duty",
            "e_deadband",
            "damping",
            "damping_band",
            "friction",
            "friction_v",
            "compress",
            "compress_p0",
            "lag_boost",
            "lag_boost_band",
        }
    )

    def _bind_state(self) -> None:
        """The views of ``_st`` (again after a copy: numpy copies views as new arrays)."""
        from controller.control import rate_kernel as rk

        st = self._st
        self._obs_p = st[rk.S_P : rk.S_P + 4]
        self._obs_v = st[rk.S_V : rk.S_V + 4]
        self._s_queue = st[rk.S_QUEUE : rk.S_QUEUE + 4]
        self._s_u = st[rk.S_U : rk.S_U + 4]
        self._s_pff_prev = st[rk.S_PFF_PREV : rk.S_PFF_PREV + 4]
        self._s_ed_prev = st[rk.S_ED_PREV : rk.S_ED_PREV + 2]
        self._s_last_pff = st[rk.S_LAST_PFF : rk.S_LAST_PFF + 4]
        self._s_last_ufb = st[rk.S_LAST_UFB : rk.S_LAST_UFB + 4]
        self._s_vc_prev = st[rk.S_VC_PREV : rk.S_VC_PREV + 4]
        self._i_has_vc = rk.S_HAS_VC
        self._i_has_v, self._i_has_pff = rk.S_HAS_V, rk.S_HAS_PFF
        self._i_has_ed, self._i_started = rk.S_HAS_ED, rk.S_STARTED

    def __setstate__(self, state: dict[str, object]) -> None:
        # copy / deepcopy / pickle: the state array is copied, its views are bound anew (the
        # observer's copied arrays are not views of it: the next tick copies them in)
        self.__dict__.update(state)
        self._bind_state()

    def __setattr__(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)
        if name in RateFormController._PACKED and "_f_pr" in self.__dict__:
            self._prepare_fast()

    @property
    def queue(self) -> FloatArray:
        """Pressure still to be delivered per couple (4,), Pa (a view of the tick's state)."""
        return self._s_queue

    @queue.setter
    def queue(self, value: FloatArray) -> None:
        self._s_queue[:] = value

    @property
    def _u(self) -> FloatArray:
        return self._s_u

    @_u.setter
    def _u(self, value: FloatArray) -> None:
        self._s_u[:] = value

    @property
    def _started(self) -> bool:
        return bool(self._st[self._i_started] > 0.5)

    @_started.setter
    def _started(self, value: bool) -> None:
        self._st[self._i_started] = 1.0 if value else 0.0

    @property
    def _p_ff_prev(self) -> FloatArray | None:
        return self._s_pff_prev.copy() if self._st[self._i_has_pff] > 0.5 else None

    @_p_ff_prev.setter
    def _p_ff_prev(self, value: FloatArray | None) -> None:
        self._st[self._i_has_pff] = 0.0 if value is None else 1.0
        if value is not None:
            self._s_pff_prev[:] = value

    @property
    def _ed_prev(self) -> tuple[float, float] | None:
        if self._st[self._i_has_ed] < 0.5:
            return None
        e0, e1 = self._s_ed_prev.tolist()
        return (e0, e1)

    @_ed_prev.setter
    def _ed_prev(self, value: tuple[float, float] | None) -> None:
        self._st[self._i_has_ed] = 0.0 if value is None else 1.0
        if value is not None:
            self._s_ed_prev[:] = value

    @property
    def _vc_prev(self) -> FloatArray | None:
        return self._s_vc_prev.copy() if self._st[self._i_has_vc] > 0.5 else None

    @_vc_prev.setter
    def _vc_prev(self, value: FloatArray | None) -> None:
        self._st[self._i_has_vc] = 0.0 if value is None else 1.0
        if value is not None:
            self._s_vc_prev[:] = value

    @property
    def last_p_ff(self) -> FloatArray:
        """Feed-forward couple pressures (4,) Pa of the last tick (a copy)."""
        return self._s_last_pff.copy()

    @last_p_ff.setter
    def last_p_ff(self, value: FloatArray) -> None:
        self._s_last_pff[:] = value

    @property
    def last_u_fb(self) -> FloatArray:
        """Feedback part (4,) of the last tick's commands (a copy)."""
        return self._s_last_ufb.copy()

    @last_u_fb.setter
    def last_u_fb(self, value: FloatArray) -> None:
        self._s_last_ufb[:] = value

    def reset(self, q: FloatArray) -> None:
        qa = np.asarray(q, dtype=np.float64)
        tau0 = self.ff.gravity(qa) if self.use_ff else np.zeros(2)
        p0, _ = self.muscles.pressures(qa, tau0, 0.0, self.p_floor)
        self.observer.reset(qa, p0)
        if isinstance(self.law, RateLaw):
            self.law.reset()
        self.queue = np.zeros(4)
        self._p_ff_prev = None
        self._ed_prev = None
        self._vc_prev = None
        self._u = np.zeros(4)
        self._started = False
        self.last_p_ff = np.zeros(4)
        self.last_u_fb = np.zeros(4)
        self._approaching = [False, False]
        self._damping_hold = [False, False]

    def _hold_damping(self, inp: ControlInput) -> None:
        """After a step approach's hand-over on a joint with ``approach_hold`` (both tick
        paths, before the tick): while the joint's dead-banded velocity error is not zero, the
        damping's memory is set to it, so the tick queues no damping increment. The arm's speed
        at the hand-over was built by the full-duty phase, not against a damping offset;
        without the hold its deceleration released the offset of that speed as a push towards
        the target (the elbow's 30 deg
        step overshot 1.5 deg with measured valves, docs/controllers.md "Step approach"). On
        the shoulder that push shortens the slow step down (2.82 -> 3.53 s with the hold); off
        by default (figures in the registry's DEFAULTS)."""
        st = self._st
        if st[self._i_has_ed] < 0.5:
            self._damping_hold = [False, False]
            return
        for j in (0, 1):
            if not self._damping_hold[j]:
                continue
            ed = _dead(float(inp.qd_ref[j] - inp.qd[j]), self.damping_band)
            self._s_ed_prev[j] = ed
            if ed == 0.0:
                self._damping_hold[j] = False

    def _approach_phase(self, inp: ControlInput, u: FloatArray) -> None:
        """The step approach, in place on the tick's commands ``u`` (4,) (both tick paths).

        Per joint with ``approach[j]`` > 0: when the reference is at rest (|qd_ref|, |qdd_ref|
        below 1e-3) and |e| exceeds ``approach[j]`` rad, both couples of the joint go to full
        duty towards the target (flexion +1 / extension -1 or the reverse) until
        |e| < ``approach_exit`` + ``approach_brake`` x (the speed towards the target): the
        feedback law's braking starts that far ahead, from the estimated angle and rate only
        (no plant model). The increments queued meanwhile (the step's feed-forward jump, the
        damping of the accelerating arm) count as delivered by the full-duty phase: the
        joint's queue is cleared at the hand-over, so they do not brake the arm a second time.
        """
        if not self._approach_on:
            return
        for j in (0, 1):
            on = self.approach[j]
            if on <= 0.0:
                continue
            e = float(inp.q_ref[j] - inp.q[j])
            still = abs(float(inp.qd_ref[j])) < 1e-3 and abs(float(inp.qdd_ref[j])) < 1e-3
            if not still:
                self._approaching[j] = False
                self._damping_hold[j] = False
                continue
            s = 1.0 if e > 0.0 else -1.0
            if not self._approaching[j] and abs(e) > on:
                self._approaching[j] = True
            if self._approaching[j]:
                closing = s * float(inp.qd[j])
                closing = closing if closing > 0.0 else 0.0
                if abs(e) < self.approach_exit + self.approach_brake * closing:
                    self._approaching[j] = False
                    self._damping_hold[j] = self.approach_hold[j]
                    self._s_queue[2 * j] = 0.0
                    self._s_queue[2 * j + 1] = 0.0
                else:
                    u[2 * j] = s
                    u[2 * j + 1] = -s

    def _q_ff(self, inp: ControlInput) -> tuple[FloatArray, FloatArray]:
        """The feed-forward point: the reference ``lead`` s ahead (angles, rates)."""
        q_ff, qd_ff = inp.q_ref, inp.qd_ref
        if self.lead > 0.0:
            q_ff = inp.q_ref + self.lead * (inp.qd_ref + 0.5 * self.lead * inp.qdd_ref)
            qd_ff = inp.qd_ref + self.lead * inp.qdd_ref
        return q_ff, qd_ff

    def _p_ff(self, inp: ControlInput) -> FloatArray:
        q_ff, qd_ff = self._q_ff(inp)
        tau = self.ff.torque(q_ff, qd_ff, inp.qdd_ref)
        if self.friction != (0.0, 0.0):
            tau = tau + np.asarray(self.friction) * np.tanh(qd_ff / self.friction_v)
        p, _ = self.muscles.pressures(q_ff, tau, inp.stiffness, self.p_floor)
        return p

    def _compression(self, q_ff: FloatArray, qd_ref: FloatArray, p: FloatArray) -> FloatArray:
        """The compression increments (4,) Pa of one tick (zeros on the first): the air the
        reference motion compresses (or expands) in each couple, which the valve must remove
        (supply) on top of the feed-forward's own increments, k n (p + p0) dV/V of the couple
        volumes at the feed-forward point ``q_ff``; records the volumes for the next tick."""
        v_ff = self._pn.volumes(q_ff)
        out = np.zeros(4)
        if self._vc_prev is not None:
            # only where the reference moves by itself (a reference that follows the arm, as
            # in a ROM assessment, has no velocity: the term would feed the arm's own motion
            # back as pressure and run away)
            moving = np.asarray(qd_ref) != 0.0
            k = np.repeat(np.where(moving, np.asarray(self.compress), 0.0), 2)
            out = (
                k * self._pn.guess.polytropic * (p + self.compress_p0) * (v_ff - self._vc_prev)
            ) / v_ff
        self._vc_prev = v_ff
        return out

    def update_reference(self, inp: ControlInput) -> FloatArray:
        """The reference (array) form of :meth:`update`: same state, same result within
        rounding (tests compare the two on random inputs)."""
        if self._damping_hold[0] or self._damping_hold[1]:
            self._hold_damping(inp)
        # present pressures: measured when available, else the (drifting) estimate
        if inp.pressure is not None and np.all(np.isfinite(inp.pressure)):
            p = np.asarray(inp.pressure, dtype=np.float64)
            self.observer.p = p.copy()
        elif self._started:
            p = self.observer.predict(self._u, inp.q, inp.dt)
        else:
            p = self.observer.p.copy()
        self._started = True
        u_ff = np.zeros(4)
        if self.use_ff:
            p_ff = self._p_ff(inp)
            if self._p_ff_prev is not None:
                self.queue += p_ff - self._p_ff_prev
            self._p_ff_prev = p_ff
            if self.damping != (0.0, 0.0):
                ed = (
                    _dead(float(inp.qd_ref[0] - inp.qd[0]), self.damping_band),
                    _dead(float(inp.qd_ref[1] - inp.qd[1]), self.damping_band),
                )
                if self._ed_prev is not None:
                    for j in (0, 1):
                        inc = self.damping[j] * (ed[j] - self._ed_prev[j])
                        self.queue[2 * j] += inc
                        self.queue[2 * j + 1] -= inc
                self._ed_prev = ed
            if self.compress != (0.0, 0.0):
                self.queue += self._compression(self._q_ff(inp)[0], inp.qd_ref, p)
            self.last_p_ff = p_ff
            u_ff = self._deliver(p, inp.q, inp.dt)
        u_fb = np.zeros(4)
        whole = self.law(inp) if isinstance(self.law, RateLaw) else None
        for j in (0, 1):
            e = float(inp.q_ref[j] - inp.q[j])
            if whole is not None:
                v = self.gain[j] * float(whole[j])
            else:
                assert not isinstance(self.law, RateLaw)
                v = self.gain[j] * self.law(j, e, float(inp.qd_ref[j] - inp.qd[j]))
            b = self.lag_boost[j]
            if b > 0.0:
                x = abs(e) - self.lag_boost_band
                if x > 0.0 and e * float(inp.qd_ref[j]) > 0.0:
                    v = v * (1.0 + b * x)
            if v != 0.0 and abs(e) > self.e_deadband:
                v = math.copysign(self.min_duty + (1.0 - self.min_duty) * min(abs(v), 1.0), v)
            u_fb[2 * j] = v
            u_fb[2 * j + 1] = -v
        self.last_u_fb = u_fb
        u = clip_commands(u_ff + u_fb)
        self._approach_phase(inp, u)
        self._u = u
        return u

    # ------------------------------------------------------------------ kernel
    def _prepare_fast(self) -> None:
        """The kernel's parameter and table vectors (repacked whenever an attribute in
        ``_PACKED`` is set)."""
        g = self._pn.guess
        m = self.model
        vol = []
        for j, spec in enumerate((m.shoulder_muscle, m.elbow_muscle)):
            jm = self._pn.muscles.joints[j]
            vol.append(
                (
                    jm.q_min,
                    jm.q_max,
                    jm.x_max / (jm.q_max - jm.q_min),
                    jm.x_max,
                    spec.max_contraction,
                    spec.length / spec.segments,
                    float(spec.segments),
                    spec.rest_diameter,
                    spec.max_diameter - spec.rest_diameter,
                    float(m.muscles_per_couple),
                    g.dead_volume,
                )
            )
        ff = self.ff
        d = ff.dyn
        inertia_terms = (
            d.ia + d.ib + d.ma * d.lca**2 + d.mb * (d.l1**2 + d.lcb**2) + d.mj2 * d.l1**2,
            d.mb * 2.0 * d.l1 * d.lcb,
            d.ib + d.mb * d.lcb**2,
            d.mb * d.l1 * d.lcb,
        )
        from controller.control import rate_kernel as rk

        mus = [
            (
                jm.q_min,
                jm.q_max,
                jm.x_max,
                jm.a0,
                jm.gamma,
                jm.p_max,
                jm.k_el,
                jm.slack_fraction,
                float(jm.n),
                jm.r,
            )
            for jm in self.muscles.joints
        ]
        law = self.law
        self._f_tab = (
            rk.pack_table((law.tables[0].packed(0), law.tables[1].packed(0)), law.k_e, law.k_d)
            if isinstance(law, TableLaw)
            else self._no_table
        )
        self._f_pr = rk.pack_params(
            (
                P_ATM,
                g.supply + P_ATM,
                g.critical_ratio,
                g.conductance * RHO0,
                g.polytropic * R_AIR * g.temperature,
                g.polytropic,
                g.supply,
                g.dead_duty,
            ),
            vol,
            (ff._g_prox, ff._g_distal),
            inertia_terms,
            ff.inertia,
            mus,
            (
                1.0 if self.use_ff else 0.0,
                self.lead,
                self.t_q,
                self.p_floor,
                self.min_duty,
                self.e_deadband,
                self.damping[0],
                self.damping[1],
                self.damping_band,
                self.friction[0],
                self.friction[1],
                self.friction_v,
                self.gain[0],
                self.gain[1],
                self.compress[0],
                self.compress[1],
                self.compress_p0,
                self.lag_boost[0],
                self.lag_boost[1],
                self.lag_boost_band,
            ),
            [g.valve_conductance(c, s) * RHO0 for c in range(4) for s in (True, False)],
        )

    def update(self, inp: ControlInput) -> FloatArray:
        """Couple commands (4,) for one tick: :meth:`update_reference` in one numba call
        (:mod:`controller.control.rate_kernel`; cost in docs/controllers.md). A
        :class:`TableLaw` is looked up inside the kernel; any other law is evaluated first, in
        Python (it sees the input only, so only the state left behind when it raises differs
        from the reference's order). Input arrays of another type (float32, int) are converted
        to float64 for the kernel; ``kernel=False`` runs :meth:`update_reference` instead."""
        tick = self._tick
        if tick is None:
            return self.update_reference(inp)
        held = self._damping_hold[0] or self._damping_hold[1]
        if held:  # undone below if the tick refuses its input (nothing may change then)
            saved = (self._s_ed_prev.copy(), list(self._damping_hold))
            self._hold_damping(inp)
        law = self.law
        tab = self._f_tab
        if tab is not self._no_table:
            l0 = l1 = 0.0  # the kernel looks the table law up itself
        else:
            l0, l1 = self._law_values(inp)
        st = self._st
        obs = self.observer
        # the observer's arrays are views of the state; resync when something replaced them
        # (reset, update_reference)
        if obs.p is not self._obs_p:
            self._obs_p[:] = obs.p
            obs.p = self._obs_p
        ov = obs._v
        if ov is not self._obs_v:
            if ov is None:
                st[self._i_has_v] = 0.0
            else:
                self._obs_v[:] = ov
                st[self._i_has_v] = 1.0
        meas = inp.pressure
        m = self._no_meas if meas is None else meas
        dt, stiff, has_p = float(inp.dt), float(inp.stiffness), meas is not None
        try:
            status = tick(
                st, self._f_pr, tab, inp.q, inp.qd, inp.q_ref, inp.qd_ref, inp.qdd_ref, m,
                has_p, dt, stiff, l0, l1,
            )  # fmt: skip
        except TypeError:  # array types outside the kernel's signature (nothing ran): convert
            f = _f64
            status = tick(
                st, self._f_pr, tab, f(inp.q), f(inp.qd), f(inp.q_ref), f(inp.qd_ref),
                f(inp.qdd_ref), f(m), has_p, dt, stiff, l0, l1,
            )  # fmt: skip
        if status != 0:  # a NaN input of the table law (nothing changed)
            if held:
                self._s_ed_prev[:] = saved[0]
                self._damping_hold = saved[1]
            assert isinstance(law, TableLaw)
            bad = status - 1
            raise law.nan_error(bad // 2, bad % 2)
        if ov is not self._obs_v and st[self._i_has_v] > 0.5:
            obs._v = self._obs_v
        self._approach_phase(inp, self._s_u)  # the observer predicts from what is sent
        return self._s_u.copy()

    def _law_values(self, inp: ControlInput) -> tuple[float, float]:
        """The feedback law's raw outputs per joint (before ``gain``), in Python."""
        law = self.law
        if isinstance(law, RateLaw):
            l0, l1 = law(inp).tolist()
            return l0, l1
        q0, q1 = inp.q.tolist()
        r0, r1 = inp.q_ref.tolist()
        w0, w1 = inp.qd_ref.tolist()
        d0, d1 = inp.qd.tolist()
        return law(0, r0 - q0, w0 - d0), law(1, r1 - q1, w1 - d1)

    def _deliver(self, p: FloatArray, q: FloatArray, dt: float) -> FloatArray:
        """Feed-forward duties that deliver the queued pressure increments; empties the queue
        by the amount the valve model says will arrive this tick."""
        v = self.observer.volumes if self.observer.volumes is not None else self._pn.volumes(q)
        d0 = self._pn.guess.dead_duty
        out = np.zeros(4)
        for c in range(4):
            qc = float(self.queue[c])
            if abs(qc) < 50.0:  # Pa: nothing worth a valve pulse
                continue
            fill, exhaust = self._pn.full_rates(float(p[c]), float(v[c]), c)
            full = max(fill if qc > 0.0 else exhaust, 1.0)
            want = abs(qc) / self.t_q
            s = min(want / full, 1.0)
            out[c] = math.copysign(d0 + (1.0 - d0) * s, qc)
            delivered = min(s * full * dt, abs(qc))
            self.queue[c] = qc - math.copysign(delivered, qc)
            if (qc > 0.0 and fill < 1.0) or (qc < 0.0 and exhaust < 1.0):
                self.queue[c] = 0.0  # at the supply / at atmosphere: nothing more to deliver
        return out
