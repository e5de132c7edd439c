"""Controllers by name: ``make_controller(name, model, profile, **options)``.

Names (``CONTROLLERS``):

- ``paper-fuzzy``: the paper's 7-set fuzzy controller, exactly (options: ``rule_file``);
- ``fuzzy-pd``: 2-input fuzzy PD + slow integral in the torque cascade with feed-forward and
  co-contraction (options below);
- ``pid``: PID baseline; ``mode="direct"`` (default: on the couple command, like the paper's
  scheme) or ``mode="cascade"`` (feedback torque in the cascade, with feed-forward);
- ``gpc``: Generalized Predictive Control in the torque cascade, CARIMA models identified
  offline on a twin with a different seed (:mod:`controller.control.gpc_models`), optionally
  adapted online by RLS (``adapt=True``).

Cascade options shared by fuzzy-pd, gpc and pid(cascade): ``inner`` ("auto" | "measured" |
"observer"), ``feedforward`` (bool), ``inertia_ff`` (bool), ``p_floor`` (Pa), ``tau_p`` (s),
``hold_band`` (Pa), ``muscle_gamma``, ``muscle_k_el``, ``valve_conductance`` (8 sonic
conductances, m^3/(s Pa): supply, exhaust per couple, as measured at commissioning by
:mod:`controller.validation.valve_id`; default: the controller's one catalogue guess).

Unknown names and options raise ValueError naming them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

from controller.control.base import ControlInput, Controller
from controller.control.cascade import CascadeController
from controller.control.fuzzy_pd import FuzzyPdLaw
from controller.control.gpc import GpcDesign, GpcLaw
from controller.control.gpc_models import identified_models
from controller.control.paper_fuzzy import PaperFuzzyController
from controller.control.pid import PidController, PidGains, PidLaw
from controller.control.pressure import PneumaticGuess
from controller.control.rate_form import RateFormController, TableLaw
from controller.model.params import RobotModel
from controller.model.patient import PatientProfile

__all__ = ["BEST_CONTROLLER", "CONTROLLERS", "DEFAULTS", "make_controller"]

CONTROLLERS: tuple[str, ...] = ("paper-fuzzy", "fuzzy-pd", "pid", "gpc")

#: The controller ``pneumarm validate`` uses by default (the best on the twin, see
#: docs/controllers.md for the numbers).
BEST_CONTROLLER = "fuzzy-pd"

_CASCADE_KEYS = (
    "inner",
    "feedforward",
    "inertia_ff",
    "p_floor",
    "tau_p",
    "hold_band",
    "hold_band_observer",
    "muscle_gamma",
    "muscle_k_el",
    "lead",
    "valve_conductance",
)

#: Default options per controller (tuned on the twin, docs/controllers.md).
DEFAULTS: dict[str, dict[str, Any]] = {
    "paper-fuzzy": {"rule_file": "paper"},
    "fuzzy-pd": {
        # torque cascade (used when the hardware has pressure sensors)
        "tau_max": (12.0, 10.0),
        "k_e": (2.0, 1.0),
        "k_d": (1.5, 0.3),
        "k_i": (250.0, 40.0),
        "i_max": (15.0, 8.0),
        "rule_file": "fuzzy-pd",
        # rate form (used without pressure sensors)
        "rate_gain": (1.0, 1.3),
        "rate_k_e": (4.0, 6.0),
        "rate_k_d": (0.2, 0.2),
        "rate_lead": 0.3,
        # delivery time constant of the queued feed-forward / damping increments, s: 0.075
        # rather than 0.05 (seed 1: circle at 80 mm/s 36.1 -> 30.3 mm, shoulder step 3.87 ->
        # 3.62 s; no more stick-slip stops in 25 runtime runs; docs/controllers.md "Speed
        # sweep"); 0.1 or more brings stops back
        "t_q": 0.075,
        "min_duty": 0.0,
        # velocity damping of the rate form (shoulder, elbow), Pa per rad/s beyond a 0.05 rad/s
        # (2.9 deg/s) dead zone: brakes the stick-slip lurch (docs/controllers.md, "Stick-slip")
        "rate_damping": (4e4, 2e4),
        "rate_damping_band": 0.05,
        # Coulomb friction / hysteresis feed-forward of the rate form (shoulder, elbow), N m:
        # tau_c tanh(qd_ref(t + lead) / rate_friction_v). A controller-side GUESS (round
        # numbers, never the twin's parameters); 0 = off until measured better
        # (docs/controllers.md "Speed sweep", "Friction feed-forward")
        "rate_friction": (0.0, 0.0),
        "rate_friction_v": 0.01,
        # step approach of the rate form: with the reference at rest and |e| above
        # rate_approach (rad, shoulder, elbow; 0 = off), both couples of the joint at full duty
        # until |e| < rate_approach_exit + rate_approach_brake x (speed towards the target),
        # then the fuzzy law (docs/controllers.md "Step approach")
        "rate_approach": (math.radians(20.0), math.radians(20.0)),
        "rate_approach_exit": math.radians(1.0),
        "rate_approach_brake": 0.15,
        # after the approach's hand-over, no damping increments until the joint has slowed to
        # the damping band (shoulder, elbow; off by default): the deceleration releases the
        # damping offset of a speed the full-duty phase built, a push towards the target. Elbow
        # 30 deg step with measured valves: seed 1 1.78 -> 1.13 s, moderate 1.79 -> 1.16 s; but
        # 0.05-0.17 s slower on the nominal twin, seed 2 and with the guessed valves; the
        # shoulder's slow step down needs the push (2.82 -> 3.53 s); docs/controllers.md
        "rate_approach_hold": (False, False),
        # compression feed-forward of the rate form (shoulder, elbow gains; 0 = off): the
        # pressure change the reference motion causes in each couple at constant air mass,
        # k n (p + rate_compress_p0) dV/V of the controller's own volume model at the
        # feed-forward point, queued for the valves on top of the feed-forward increments.
        # p0 = 0 (gauge pressure: a nearly empty muscle is limp), not p_atm: with p_atm the
        # slow descents to rest over-vent (seed 1 sweep, shoulder 40 s from rest 2.01 -> 3.15
        # deg at k = (1, 1)). Seed 1 passive, off -> on: shoulder tracking 12.49 -> 10.96 deg,
        # circle at 80 mm/s 30.3 -> 21.1 mm (figures in the commit that added it)
        "rate_compress": (2.0, 1.0),
        "rate_compress_p0": 0.0,
        # lag boost of the rate form's feedback (shoulder, elbow, 1/rad; 0 = off): while a
        # joint lags its moving reference (e = q_ref - q with the sign of qd_ref) by more than
        # rate_lag_boost_band, the feedback is scaled by 1 + b (|e| - band): 1 per degree at the
        # shoulder, 2 at the elbow (2 at the shoulder: the nominal twin's 20 s shoulder run from
        # rest 1.48 -> 1.60 deg). Seed 1 passive, off -> on: shoulder tracking 10.96 -> 10.67
        # deg, circle at 80 mm/s 21.1 -> 18.3 mm (figures in the commit that added it)
        "rate_lag_boost": (1.0 / math.radians(1.0), 2.0 / math.radians(1.0)),
        "rate_lag_boost_band": math.radians(1.0),
    },
    "pid": {
        "mode": "direct",
        "kp": (12.0, 12.0),
        "ki": (6.0, 6.0),
        "kd": (0.5, 0.3),
        "t_f": 0.03,
        "i_max": (0.4, 0.4),
    },
    "gpc": {
        "ts": 0.04,
        "n2": 25,
        "nu": 1,
        "lam": (1e-2, 1e-1),
        "u_max": (30.0, 8.0),
        "adapt": False,
    },
}


def _split(options: dict[str, Any], allowed: tuple[str, ...], name: str) -> dict[str, Any]:
    unknown = sorted(set(options) - set(allowed) - set(_CASCADE_KEYS))
    if unknown:
        raise ValueError(
            f"unknown option(s) {', '.join(unknown)} for controller {name!r}; "
            f"known: {', '.join(sorted(set(allowed) | set(_CASCADE_KEYS)))}"
        )
    return {k: v for k, v in options.items() if k in _CASCADE_KEYS}


def _with_guess(
    cas: dict[str, Any], model: RobotModel, valves: Sequence[float] | None
) -> dict[str, Any]:
    """``cas`` with ``valve_conductance`` (else the unit's measured ``valves``, when given)
    turned into the pneumatic ``guess``."""
    if "valve_conductance" not in cas and valves is None:
        return cas
    out = dict(cas)
    vals = out.pop("valve_conductance", valves)
    try:
        valves = tuple(float(x) for x in vals)
    except (TypeError, ValueError):
        raise ValueError(f"valve_conductance must be 8 numbers, m^3/(s Pa), got {vals!r}") from None
    try:
        out["guess"] = PneumaticGuess(supply=model.max_pressure, valves=valves)
    except ValueError as exc:
        raise ValueError(f"valve_conductance: {exc}") from None
    return out


def _flags(v: Any) -> tuple[bool, bool]:
    """Two booleans (one per joint) from a bool or a pair; anything else raises ValueError."""
    pair = (v, v) if isinstance(v, bool) else tuple(v) if isinstance(v, list | tuple) else ()
    if len(pair) != 2 or not all(isinstance(x, bool) for x in pair):
        raise ValueError(f"expected two booleans (shoulder, elbow), got {v!r}")
    return (pair[0], pair[1])


def _pair(v: Any) -> tuple[float, float]:
    if isinstance(v, int | float):
        return (float(v), float(v))
    a, b = v
    return (float(a), float(b))


class AutoInner(Controller):
    """Chooses, on the first tick, between a torque cascade (when the hardware reports couple
    pressures and ``inner`` allows it) and the rate form (no pressure sensors), and keeps it."""

    def __init__(self, name: str, inner: str, cascade: Controller, rate: Controller | None) -> None:
        if inner not in ("auto", "measured", "observer", "rate"):
            raise ValueError(
                f"inner must be 'auto', 'measured', 'observer' or 'rate', got {inner!r}"
            )
        if inner == "rate" and rate is None:
            raise ValueError(f"controller {name!r} has no rate form")
        self.name = name
        self.inner = inner
        self.cascade = cascade
        self.rate = rate
        self.active: Controller | None = None
        self._q0: Any = None

    def reset(self, q: Any) -> None:
        self.cascade.reset(q)
        if self.rate is not None:
            self.rate.reset(q)
        self.active = None

    def update(self, inp: ControlInput) -> Any:
        if self.active is None:
            has_p = inp.pressure is not None
            use_rate = self.rate is not None and (
                self.inner == "rate" or (self.inner == "auto" and not has_p)
            )
            self.active = self.rate if use_rate and self.rate is not None else self.cascade
        return self.active.update(inp)


def _fuzzy_pd(
    model: RobotModel,
    profile: PatientProfile | None,
    o: dict[str, Any],
    valves: Sequence[float] | None = None,
) -> Controller:
    rate_keys = (
        "rate_gain",
        "rate_k_e",
        "rate_k_d",
        "rate_lead",
        "t_q",
        "min_duty",
        "rate_damping",
        "rate_damping_band",
        "rate_friction",
        "rate_friction_v",
        "rate_approach",
        "rate_approach_exit",
        "rate_approach_brake",
        "rate_approach_hold",
        "rate_compress",
        "rate_compress_p0",
        "rate_lag_boost",
        "rate_lag_boost_band",
    )
    known = (*DEFAULTS["fuzzy-pd"], "lag_band", *rate_keys)
    cas = _with_guess(_split(o, known, "fuzzy-pd"), model, valves)
    p = {**DEFAULTS["fuzzy-pd"], **{k: v for k, v in o.items() if k not in _CASCADE_KEYS}}
    inner = str(cas.pop("inner", "auto"))
    law = FuzzyPdLaw(
        tau_max=_pair(p["tau_max"]),
        k_e=_pair(p["k_e"]),
        k_d=_pair(p["k_d"]),
        k_i=_pair(p["k_i"]),
        i_max=_pair(p["i_max"]),
        lag_band=_pair(p.get("lag_band", (2.0, 0.5))),
        rule_file=p["rule_file"],
    )
    cascade_inner = "observer" if inner in ("observer", "rate") else inner
    cas_opts = {"lead": 0.5, "tau_p": 0.04, "hold_band": 1500.0, **cas}
    c = CascadeController(model, law, profile, inner=cascade_inner, **cas_opts)  # type: ignore[arg-type]
    c.name = "fuzzy-pd"
    # the per-joint fuzzy table, looked up inside the rate kernel (no Python call per tick)
    rate_law = TableLaw.from_rule_file(p["rule_file"], _pair(p["rate_k_e"]), _pair(p["rate_k_d"]))
    rate_opts = {
        k: cas[k]
        for k in ("feedforward", "inertia_ff", "p_floor", "muscle_gamma", "muscle_k_el", "guess")
        if k in cas
    }
    r = RateFormController(
        model,
        rate_law,
        profile,
        gain=_pair(p["rate_gain"]),
        lead=float(p["rate_lead"]),
        t_q=float(p["t_q"]),
        min_duty=float(p["min_duty"]),
        damping=_pair(p["rate_damping"]),
        damping_band=float(p["rate_damping_band"]),
        friction=_pair(p["rate_friction"]),
        friction_v=float(p["rate_friction_v"]),
        approach=_pair(p["rate_approach"]),
        approach_exit=float(p["rate_approach_exit"]),
        approach_brake=float(p["rate_approach_brake"]),
        approach_hold=_flags(p["rate_approach_hold"]),
        compress=_pair(p["rate_compress"]),
        compress_p0=float(p["rate_compress_p0"]),
        lag_boost=_pair(p["rate_lag_boost"]),
        lag_boost_band=float(p["rate_lag_boost_band"]),
        **rate_opts,
    )
    return AutoInner("fuzzy-pd", inner, c, r)


def _pid(
    model: RobotModel,
    profile: PatientProfile | None,
    o: dict[str, Any],
    valves: Sequence[float] | None = None,
) -> Controller:
    cas = _split(o, (*DEFAULTS["pid"], "t_t", "lag_band"), "pid")
    p = {**DEFAULTS["pid"], **{k: v for k, v in o.items() if k not in _CASCADE_KEYS}}
    kp, ki, kd, im = _pair(p["kp"]), _pair(p["ki"]), _pair(p["kd"]), _pair(p["i_max"])
    t_t = float(p.get("t_t", 0.2))
    mode = p["mode"]
    u_max = 1.0 if mode == "direct" else 1e6
    gains = [PidGains(kp[j], ki[j], kd[j], float(p["t_f"]), t_t, u_max, im[j]) for j in (0, 1)]
    if mode == "direct":
        if cas:
            raise ValueError(f"pid mode='direct' takes no cascade options, got {sorted(cas)}")
        return PidController(gains[0], gains[1])
    if mode != "cascade":
        raise ValueError(f"pid mode must be 'direct' or 'cascade', got {mode!r}")
    law = PidLaw(gains[0], gains[1], _pair(p.get("lag_band", (2.0, 0.5))))
    c = CascadeController(model, law, profile, **_with_guess(cas, model, valves))
    c.name = "pid"
    return c


def _gpc(
    model: RobotModel,
    profile: PatientProfile | None,
    o: dict[str, Any],
    valves: Sequence[float] | None = None,
) -> Controller:
    cas = _with_guess(_split(o, (*DEFAULTS["gpc"], "models"), "gpc"), model, valves)
    p = {**DEFAULTS["gpc"], **{k: v for k, v in o.items() if k not in _CASCADE_KEYS}}
    sh, el = p.get("models") or identified_models()
    lam, umax = _pair(p["lam"]), _pair(p["u_max"])
    designs = [GpcDesign(1, int(p["n2"]), int(p["nu"]), lam[j], umax[j]) for j in (0, 1)]
    law = GpcLaw(sh, el, designs[0], designs[1], ts=float(p["ts"]), adapt=bool(p["adapt"]))
    c = CascadeController(model, law, profile, **cas)
    c.name = "gpc"
    return c


def _paper(
    model: RobotModel,
    profile: PatientProfile | None,
    o: dict[str, Any],
    valves: Sequence[float] | None = None,
) -> Controller:
    unknown = sorted(set(o) - {"rule_file", "error_scale"})
    if unknown:
        raise ValueError(
            f"unknown option(s) {', '.join(unknown)} for controller 'paper-fuzzy' (it is exactly "
            "the paper's: only rule_file and error_scale, the membership scale, can be chosen)"
        )
    return PaperFuzzyController(o.get("rule_file", "paper"), _pair(o.get("error_scale", 1.0)))


_Factory = Callable[
    [RobotModel, PatientProfile | None, dict[str, Any], Sequence[float] | None], Controller
]
_FACTORIES: dict[str, _Factory] = {
    "paper-fuzzy": _paper,
    "fuzzy-pd": _fuzzy_pd,
    "pid": _pid,
    "gpc": _gpc,
}


def make_controller(
    name: str,
    model: RobotModel,
    profile: PatientProfile | None = None,
    *,
    valves: Sequence[float] | None = None,
    **options: Any,
) -> Controller:
    """A new controller by name (``CONTROLLERS``) for the robot and the patient's profile.

    The profile feeds the feed-forward (patient's arm from Dempster/Winter); without it the
    model-based controllers compensate the robot alone. ``valves``: the unit's measured valve
    conductances (8, m^3/(s Pa); the rig file's [valves]), a property of the robot rather than
    an option: the controllers with a pneumatic model (fuzzy-pd, gpc, pid cascade) use them, an
    explicit ``valve_conductance`` option wins, the others (paper-fuzzy, pid direct) have none
    to use. Raises ValueError for an unknown name or option (the message lists the known
    ones)."""
    try:
        factory = _FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; known: {', '.join(CONTROLLERS)}") from None
    return factory(model, profile, dict(options), valves)
