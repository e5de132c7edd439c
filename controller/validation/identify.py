"""Offline identification of the GPC's CARIMA models on a twin (``python -m
controller.validation.identify``), on a parameter draw the validation never uses.

Per joint: the torque cascade (feed-forward, approximate muscle model, inner pressure loop on
the observer) holds a mid-range pose under a slow PI (so the test does not drift) while a PRBS
of +-``amplitude`` N m is added to the feedback torque; the feedback torque actually applied
(u) and the sensor angle (y) are sampled every ``ts`` s and fitted with
:func:`controller.control.gpc.fit_arx` (A Delta y = B Delta u, na = 2, nb = 2). Run with
``--write`` to print the module text for :mod:`controller.control.gpc_models`.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput
from controller.control.cascade import CascadeController, TorqueLaw
from controller.control.gpc import Carima, fit_arx, step_response
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.validation.loop import run_reference
from controller.validation.references import Reference, step_reference
from controller.validation.run import profile_for

__all__ = ["IDENTIFICATION_SEED", "identify"]

FloatArray = npt.NDArray[np.float64]

#: Twin draw used for identification; the validation's default seeds are 1..N, never this one.
IDENTIFICATION_SEED = 9001


class _PrbsLaw(TorqueLaw):
    """Slow PI on the error (keeps the pose) + a PRBS torque on one joint; logs u."""

    def __init__(self, joint: int, amplitude: float, hold_s: float, seed: int) -> None:
        self.joint = joint
        self.amp = amplitude
        self.hold = hold_s
        self.rng = np.random.default_rng(seed)
        self.kp = (30.0, 8.0)
        self.ki = (20.0, 5.0)
        self.reset()

    def reset(self) -> None:
        self.i = np.zeros(2)
        self.level = 0.0
        self.t_next = 0.0
        self.log_t: list[float] = []
        self.log_u: list[float] = []

    def torque(self, inp: ControlInput, e: FloatArray, ed: FloatArray) -> FloatArray:
        if inp.t >= self.t_next:
            self.level = self.amp * float(self.rng.choice([-1.0, 1.0]))
            self.t_next = inp.t + self.hold * float(self.rng.integers(1, 4))
        out = np.empty(2)
        for j in (0, 1):
            self.i[j] += inp.dt * self.ki[j] * float(e[j])
            out[j] = self.kp[j] * float(e[j]) + self.i[j]
        pid_j = out[self.joint]
        out[self.joint] = pid_j + (self.level if inp.t > 3.0 else 0.0)
        self.log_t.append(inp.t)
        self.log_u.append(float(out[self.joint]))
        return out


def identify(
    model: RobotModel | None = None,
    seed: int = IDENTIFICATION_SEED,
    duration: float = 60.0,
    ts: float = 0.04,
    rate_hz: float = 200.0,
) -> dict[str, Any]:
    """Identify both joints; returns {"shoulder": {"a", "b", ...}, "elbow": {...}, "seed"}."""
    from controller.validation.twin import twin_factory

    model = model or default_robot()
    factory = twin_factory(model, seed, "passive", 80.0)
    q0 = np.array([units.deg(-45.0), units.deg(60.0)])
    out: dict[str, Any] = {"seed": seed, "ts_s": ts, "patient": "passive-80kg"}
    for joint, name, amp in ((0, "shoulder", 4.0), (1, "elbow", 1.0)):
        ref0 = step_reference(q0, joint, 0.0, rate_hz, settle=duration, hold=0.0, back=False)
        ref = Reference("identify", ref0.t, ref0.q, ref0.qd, ref0.qdd)
        law = _PrbsLaw(joint, amp, ts * 3, seed + joint)
        ctrl = CascadeController(model, law, profile_for(model, 80.0), inner="observer")
        plant = factory(q0)
        try:
            rec = run_reference(plant.hardware, ctrl, ref, rate_hz, None)
        finally:
            plant.close()
        k = max(1, round(ts * rate_hz))
        start = round(3.0 * rate_hz)
        y = rec.q_sensor[start::k, joint]
        u = np.asarray(law.log_u)[start::k]
        m = min(y.size, u.size)
        fit = fit_arx(u[:m], y[:m], 2, 2)
        g = step_response(fit, 50)
        out[name] = {
            "a": list(fit.a),
            "b": list(fit.b),
            "dc_gain_deg_per_nm": units.to_deg(fit.dc_gain),
            "step_2s_deg_per_nm": units.to_deg(float(g[-1])),
            "samples": int(m),
        }
    return out


def module_text(res: dict[str, Any]) -> str:
    """The coefficient lines for controller/control/gpc_models.py."""
    sh, el = res["shoulder"], res["elbow"]

    def c(d: dict[str, Any]) -> str:
        a = ", ".join(f"{v:.6g}" for v in d["a"])
        b = ", ".join(f"{v:.6g}" for v in d["b"])
        return f"Carima(a=({a}), b=({b}))"

    return f"_SHOULDER = {c(sh)}\n_ELBOW = {c(el)}\n"


def _check(models: tuple[Carima, Carima]) -> None:  # pragma: no cover - CLI helper
    for m in models:
        print(m, "dc gain", m.dc_gain)


def main() -> None:  # pragma: no cover - CLI
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seed", type=int, default=IDENTIFICATION_SEED)
    ap.add_argument("--duration", type=float, default=60.0)
    ap.add_argument("--write", action="store_true")
    args = ap.parse_args()
    res = identify(seed=args.seed, duration=args.duration)
    print(json.dumps(res, indent=2))
    if args.write:
        print(module_text(res))


if __name__ == "__main__":  # pragma: no cover
    main()
