"""CARIMA models of the two joints for ``gpc``, identified OFFLINE on the twin.

Provenance: ``python -m controller.validation.identify --write`` (a step test of the feedback
torque of the torque cascade, +-3 N m shoulder / +-0.8 N m elbow, every 3 s, around
theta1 = -45 deg, theta2 = 60 deg, on the twin drawn with ``TwinParams.sample(9001)``, a seed the
validation never uses; patient "passive" 80 kg), a stable second-order model fitted to the
averaged step response, sample time 40 ms. Units: y rad, u N m.

Measured there: static gain 0.44 deg/(N m) shoulder, 8.5 deg/(N m) elbow. The same test on
seed 5 gives 0.10 and 6.3: the units of the twin differ by that much (muscle efficiency,
valves, friction), which is why ``gpc`` can also adapt its model online (``adapt=True``).
"""

from __future__ import annotations

from controller.control.gpc import Carima

__all__ = ["IDENTIFICATION", "identified_models"]

#: How the coefficients were obtained.
IDENTIFICATION: dict[str, object] = {
    "command": "python -m controller.validation.identify --write",
    "seed": 9001,
    "ts_s": 0.04,
    "static_gain_deg_per_nm": {"shoulder": 0.44, "elbow": 8.65},
}

_SHOULDER = Carima(a=(-1.5677, 0.614417), b=(-0.000340143, 0.000700513))
_ELBOW = Carima(a=(-1.86835, 0.872686), b=(0.000579621, 7.4682e-05))


def identified_models() -> tuple[Carima, Carima]:
    """(shoulder, elbow) CARIMA models, rad per N m, 40 ms samples."""
    return _SHOULDER, _ELBOW
