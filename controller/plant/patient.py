"""Patient models (plant-model.md section 6): who is strapped to the twin.

A :class:`PatientParams` is the patient's arm (body mass -> segment masses/inertias through an
anthropometric table), passive joint mechanics, stretch-reflex spasticity, voluntary torque
towards an intent and tremor. Presets by name (:func:`patient_preset`):

    none                              robot only
    passive[-NNkg]                    relaxed arm, passive mechanics only (default 80 kg)
    spastic-(mild|moderate|severe)[-NNkg]
    active[-NNkg]                     passive + voluntary torque towards q_intent(t)
    tremor[-NNkg]                     passive + 5 Hz tremor

All numbers are [U] (plant-model section 6.2/6.3 give the structure and loose ranges); the
severity presets follow plant-model's table tied to the Modified Ashworth Scale. Human joint
angles coincide with the robot's (the arm is strapped along the links; docs/conventions.md).

Sign conventions: the passive torque ``tau_pass`` resists (the patient applies -tau_pass to
the robot); a reflex group applies its activation as torque in its own direction: flexors
+a (towards flexion), extensors -a. Groups: 0 shoulder flexors, 1 shoulder extensors,
2 elbow flexors, 3 elbow extensors. A group's stretch is measured from its shortest position:
flexors q_anat_hi - q, extensors q - q_anat_lo; its stretch velocity is the rate of that.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace

from controller.model import units

__all__ = [
    "PATIENT_PRESETS",
    "PassiveJoint",
    "PatientParams",
    "ReflexGroup",
    "Tremor",
    "Voluntary",
    "patient_preset",
]


@dataclass(frozen=True, slots=True)
class PassiveJoint:
    """tau_pass = k0 (q - q_rest) + b qd + t_end [exp((q - q_hi)/w) - exp((q_lo - q)/w)] (N m);
    t_end is the end-range torque reached at the anatomical limits q_lo/q_hi (rad)."""

    k0: float  # N m/rad
    q_rest: float  # rad
    damping: float  # N m s/rad
    end_torque: float  # N m
    q_lo: float  # rad
    q_hi: float  # rad
    end_width: float  # rad


@dataclass(frozen=True, slots=True)
class ReflexGroup:
    """Velocity-dependent stretch reflex of one muscle group (plant-model 6.3):
    a_cmd = G_v max(0, v - v_th) + G_p max(0, s - (lambda0 - mu v)), delayed by the reflex
    delay, first-order activation, torque = direction * min(t_max, a)."""

    on: bool = False
    gain_velocity: float = 0.0  # N m per rad/s
    threshold_velocity: float = 0.0  # rad/s
    gain_position: float = 0.0  # N m per rad
    threshold_stretch: float = 0.0  # rad of stretch (lambda0)
    threshold_slope: float = 0.0  # s (mu)
    torque_max: float = 0.0  # N m


@dataclass(frozen=True, slots=True)
class Voluntary:
    """tau_vol = effort * clip(K_h (q_intent - q) - D_h qd, +-t_max) per joint."""

    on: bool = False
    stiffness: tuple[float, float] = (15.0, 10.0)  # N m/rad
    damping: tuple[float, float] = (1.0, 0.5)  # N m s/rad
    torque_max: tuple[float, float] = (10.0, 5.0)  # N m
    effort: float = 1.0


@dataclass(frozen=True, slots=True)
class Tremor:
    """tau = A sin(2 pi f t + phase) per joint."""

    amplitude: tuple[float, float] = (0.0, 0.0)  # N m
    frequency: tuple[float, float] = (5.0, 5.0)  # Hz
    phase: tuple[float, float] = (0.0, 1.3)  # rad


@dataclass(frozen=True, slots=True)
class PatientParams:
    """One patient. ``body_mass`` 0 means no arm (robot only)."""

    name: str
    body_mass: float  # kg
    passive: tuple[PassiveJoint, PassiveJoint]
    reflex: tuple[ReflexGroup, ReflexGroup, ReflexGroup, ReflexGroup]
    activation_time: float = 0.04  # s
    reflex_delay: float = 0.04  # s
    voluntary: Voluntary = Voluntary()
    tremor: Tremor = Tremor()

    @property
    def present(self) -> bool:
        return self.body_mass > 0.0


_D = units.deg

_SHOULDER = PassiveJoint(
    k0=2.0, q_rest=_D(-60.0), damping=0.4, end_torque=4.0,
    q_lo=_D(-140.0), q_hi=_D(85.0), end_width=_D(10.0),
)  # fmt: skip
_ELBOW = PassiveJoint(
    k0=1.0, q_rest=_D(60.0), damping=0.2, end_torque=3.0,
    q_lo=_D(-5.0), q_hi=_D(145.0), end_width=_D(8.0),
)  # fmt: skip
_OFF = ReflexGroup()

# Severity: elbow-flexor numbers (v_th deg/s, G_v N m/(deg/s), t_max N m from plant-model 6.3;
# G_p N m/rad, lambda0 deg of stretch, mu s and the passive scale are assumptions).
_SEVERITY: dict[str, dict[str, float]] = {
    "mild": {"vth": 125.0, "gv": 0.005, "tmax": 2.0, "gp": 0.5, "lam": 140.0, "passive": 1.2},
    "moderate": {"vth": 60.0, "gv": 0.02, "tmax": 5.0, "gp": 2.0, "lam": 110.0, "passive": 1.5},
    "severe": {"vth": 20.0, "gv": 0.05, "tmax": 9.0, "gp": 5.0, "lam": 80.0, "passive": 2.0},
}
SHOULDER_SCALE = 2.5  # plant-model 6.3: shoulder x2-3
THRESHOLD_SLOPE = 0.3  # s: the stretch threshold falls 30 deg per 100 deg/s

PATIENT_PRESETS = (
    "none",
    "passive-60kg",
    "passive-80kg",
    "passive-100kg",
    "spastic-mild",
    "spastic-moderate",
    "spastic-severe",
    "active-80kg",
    "tremor-80kg",
)

_NAME = re.compile(r"^(none|passive|active|tremor|spastic-(mild|moderate|severe))(?:-(\d+)kg)?$")


def _scaled(p: PassiveJoint, s: float) -> PassiveJoint:
    return replace(p, k0=p.k0 * s, damping=p.damping * s)


def _spastic(sev: dict[str, float], shoulder: bool) -> ReflexGroup:
    k = SHOULDER_SCALE if shoulder else 1.0
    # The shoulder extensors' stretch is measured from q_lo (-140 deg): their threshold is
    # placed the same angular distance into the robot's range as the elbow flexors'.
    lam = _D(sev["lam"]) + (_D(50.0) if shoulder else 0.0)
    return ReflexGroup(
        on=True,
        gain_velocity=k * sev["gv"] / _D(1.0),
        threshold_velocity=_D(sev["vth"]),
        gain_position=k * sev["gp"],
        threshold_stretch=lam,
        threshold_slope=THRESHOLD_SLOPE,
        torque_max=k * sev["tmax"],
    )


def patient_preset(name: str) -> PatientParams:
    """A patient by preset name (see the module docstring); ValueError for unknown names."""
    m = _NAME.match(name.strip().lower()) if isinstance(name, str) else None
    if m is None:
        raise ValueError(
            f"unknown patient preset {name!r}: expected one of {', '.join(PATIENT_PRESETS)}"
            " (an optional -NNkg suffix sets the body mass)"
        )
    kind, severity, mass_s = m.group(1), m.group(2), m.group(3)
    if kind == "none":
        if mass_s is not None:
            raise ValueError(f"patient preset {name!r}: 'none' takes no body mass")
        return PatientParams(
            name="none", body_mass=0.0, passive=(_SHOULDER, _ELBOW),
            reflex=(_OFF, _OFF, _OFF, _OFF),
        )  # fmt: skip
    mass = float(mass_s) if mass_s is not None else 80.0
    if not 40.0 <= mass <= 150.0:
        raise ValueError(f"patient preset {name!r}: body mass {mass} kg outside 40..150 kg")
    base = PatientParams(
        name=name, body_mass=mass, passive=(_SHOULDER, _ELBOW), reflex=(_OFF, _OFF, _OFF, _OFF)
    )
    if kind == "active":
        return replace(base, voluntary=Voluntary(on=True))
    if kind == "tremor":
        return replace(base, tremor=Tremor(amplitude=(0.5, 0.5), frequency=(4.6, 5.2)))
    if severity is not None:
        sev = _SEVERITY[severity]
        s = sev["passive"]
        # Typical post-stroke pattern in this plane: elbow flexors and shoulder extensors
        # (resisting arm raising) are the spastic groups.
        return replace(
            base,
            passive=(_scaled(_SHOULDER, s), _scaled(_ELBOW, s)),
            reflex=(_OFF, _spastic(sev, True), _spastic(sev, False), _OFF),
        )
    return base
