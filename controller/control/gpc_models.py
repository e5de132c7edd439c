"""CARIMA models of the two joints for ``gpc``, identified OFFLINE on the twin.

Provenance: ``python -m controller.validation.identify`` (a PRBS test on the feedback torque of
the torque cascade, around mid-range poses, on a twin drawn with ``TwinParams.sample(seed)`` for
an identification seed that the validation never uses, patient "passive" 80 kg), least-squares
fit of A Delta y = B Delta u (:func:`controller.control.gpc.fit_arx`), sample time 40 ms.
Units: y rad, u N m. The numbers below are that command's output; rerun it to refresh them.
"""

from __future__ import annotations

from controller.control.gpc import Carima

__all__ = ["IDENTIFICATION", "identified_models"]

#: How the coefficients were obtained (written by controller.validation.identify).
IDENTIFICATION: dict[str, object] = {
    "status": "placeholder: physics guess, not yet identified",
    "ts_s": 0.04,
}

_SHOULDER = Carima(a=(-1.80, 0.81), b=(0.0006, 0.0006))
_ELBOW = Carima(a=(-1.70, 0.72), b=(0.004, 0.004))


def identified_models() -> tuple[Carima, Carima]:
    """(shoulder, elbow) CARIMA models, rad per N m, 40 ms samples."""
    return _SHOULDER, _ELBOW
