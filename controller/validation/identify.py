"""Offline identification of the GPC's CARIMA models: a step test on a twin drawn with a seed
the validation never uses (``python -m controller.validation.identify [--write]``).

Per joint, the torque cascade (feed-forward, approximate muscle model, inner pressure loop on
the observer) first holds a mid-range pose (theta1 = -45 deg, theta2 = 60 deg) under a firm PI
for 10 s; then the PI is frozen (its integral held, no proportional action) and the feedback
torque is stepped alternately by +A and -A every ``period`` s. The responses of the true angle to
every edge (sign-normalised, relative to the angle at the edge, sampled every ``ts`` s) are
averaged into one step response g(k) (rad per N m), and a stable second-order discrete model
with two real poles and one zero, B(z^-1) / A(z^-1) with a one-sample delay, is fitted to it by
least squares (scipy). The step response of a plant with friction and hysteresis depends on the
step size; A is chosen near the feedback torques of normal operation.

The true angle is used because it is a lab's bench test with an external reference (the
quantised potentiometer would bias the fit); only the resulting coefficients reach the
controller, through :mod:`controller.control.gpc_models`.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput
from controller.control.cascade import CascadeController, TorqueLaw
from controller.control.gpc import Carima, step_response
from controller.control.rate_form import RateLaw
from controller.model import units
from controller.model.params import RobotModel, default_robot
from controller.validation.loop import run_reference
from controller.validation.references import Reference, step_reference
from controller.validation.run import profile_for

__all__ = [
    "IDENTIFICATION_SEED",
    "fit_integrating",
    "fit_step_response",
    "identify",
    "identify_rate",
    "module_text",
]

FloatArray = npt.NDArray[np.float64]

#: Twin draw used for identification; the validation's seeds are 0 (nominal) and 1..N.
IDENTIFICATION_SEED = 9001
SETTLE = 10.0


class _StepTestLaw(TorqueLaw):
    """Firm PI until SETTLE s, then the integral frozen and +-amp steps on one joint."""

    def __init__(self, joint: int, amp: float, period: float) -> None:
        self.joint = joint
        self.amp = amp
        self.period = period
        self.reset()

    def reset(self) -> None:
        self.i = np.zeros(2)

    def level(self, t: float) -> float:
        if t < SETTLE + self.period:
            return 0.0
        k = int((t - SETTLE) // self.period)
        return self.amp if k % 2 == 1 else -self.amp

    def torque(self, inp: ControlInput, e: FloatArray, ed: FloatArray) -> FloatArray:
        firm = inp.t < SETTLE
        gains = (60.0, 15.0)
        out = np.empty(2)
        for j in (0, 1):
            if firm:
                self.i[j] += inp.dt * gains[j] * float(e[j])
            out[j] = (gains[j] * float(e[j]) if firm else 0.0) + self.i[j]
        out[self.joint] += self.level(inp.t)
        return out


def _model_of(th: FloatArray) -> Carima:
    p1 = 1.0 / (1.0 + np.exp(-th[0]))
    p2 = 1.0 / (1.0 + np.exp(-th[1]))
    gain, z = float(th[2]), float(th[3])
    a1, a2 = -(p1 + p2), p1 * p2
    bsum = gain * (1.0 + a1 + a2)
    return Carima(a=(float(a1), float(a2)), b=(float(bsum * (1.0 - z)), float(bsum * z)))


def fit_step_response(g: FloatArray) -> Carima:
    """Stable second-order model (real poles in (0, 1), static gain, zero) whose unit-step
    response matches g (g[k] = response k + 1 samples after the step) in least squares."""
    from scipy.optimize import least_squares

    n = g.size

    def resid(th: FloatArray) -> FloatArray:
        return step_response(_model_of(th), n) - g

    best = None
    gain0 = float(np.mean(g[-max(1, n // 5) :]))
    for p0 in (0.3, 0.6, 0.8, 0.9):
        th0 = np.array([np.log(p0 / (1 - p0)), np.log(0.5 * p0 / (1 - 0.5 * p0)), gain0, 0.3])
        r = least_squares(resid, th0, max_nfev=2000)
        if best is None or r.cost < best.cost:
            best = r
    assert best is not None
    return _model_of(best.x)


def identify(
    model: RobotModel | None = None,
    seed: int = IDENTIFICATION_SEED,
    period: float = 3.0,
    cycles: int = 4,
    ts: float = 0.04,
    rate_hz: float = 200.0,
) -> dict[str, Any]:
    """Step-test both joints; returns {"shoulder": {"a", "b", ...}, "elbow": {...}, "seed"}."""
    from controller.validation.twin import twin_factory

    model = model or default_robot()
    factory = twin_factory(model, seed, "passive", 80.0)
    q0 = np.array([units.deg(-45.0), units.deg(60.0)])
    out: dict[str, Any] = {"seed": seed, "ts_s": ts, "patient": "passive-80kg", "period_s": period}
    duration = SETTLE + period * (2 * cycles + 1)
    for joint, name, amp in ((0, "shoulder", 3.0), (1, "elbow", 0.8)):
        ref0 = step_reference(q0, joint, 0.0, rate_hz, settle=duration, hold=0.0, back=False)
        ref = Reference("identify", ref0.t, ref0.q, ref0.qd, ref0.qdd)
        law = _StepTestLaw(joint, amp, period)
        ctrl = CascadeController(model, law, profile_for(model, 80.0), inner="observer")
        plant = factory(q0)
        try:
            rec = run_reference(plant.hardware, ctrl, ref, rate_hz, plant.true_angles)
        finally:
            plant.close()
        k = max(1, round(ts * rate_hz))
        n = int(period / ts) - 1
        resp = []
        for edge in range(2, 2 * cycles + 1):
            t_edge = SETTLE + edge * period
            i0 = round(t_edge * rate_hz)
            sign = 1.0 if law.level(t_edge + 1e-6) > 0 else -1.0
            y = rec.q_true[i0 : i0 + (n + 1) * k : k, joint]
            if y.size == n + 1:
                resp.append(sign * (y[1:] - y[0]) / (2.0 * amp))
        g = np.mean(np.asarray(resp), axis=0)
        fit = fit_step_response(g)
        out[name] = {
            "a": list(fit.a),
            "b": list(fit.b),
            "dc_gain_deg_per_nm": units.to_deg(fit.dc_gain),
            "measured_gain_deg_per_nm": units.to_deg(float(g[-1])),
            "fit_rms_deg_per_nm": units.to_deg(
                float(np.sqrt(np.mean((step_response(fit, g.size) - g) ** 2)))
            ),
            "edges": len(resp),
        }
    return out


class _RateStepLaw(RateLaw):
    """Rate form: firm P on the error until SETTLE s, then +-amp joint commands on one joint,
    alternating every ``period`` s, the other joint held by the P."""

    def __init__(self, joint: int, amp: float, period: float) -> None:
        self.joint = joint
        self.amp = amp
        self.period = period
        self.log: list[float] = []

    def reset(self) -> None:
        self.log = []

    def level(self, t: float) -> float:
        if t < SETTLE:
            return 0.0
        k = int((t - SETTLE) // self.period)
        return self.amp if k % 2 == 0 else -self.amp

    def __call__(self, inp: ControlInput) -> FloatArray:
        v = np.clip(8.0 * (inp.q_ref - inp.q), -1.0, 1.0)
        if inp.t >= SETTLE:
            v[self.joint] = self.level(inp.t)
        self.log.append(float(v[self.joint]))
        return np.asarray(v, dtype=np.float64)


def fit_integrating(u: FloatArray, y: FloatArray) -> Carima:
    """y(t) = B/A u(t-1) with A = (1 - z^-1)(1 - p z^-1) (the pressure integrates the valve
    command), B = g ((1 - z) + z z^-1): fitted on the simulation error with a constant offset
    (scipy least squares)."""
    from scipy.optimize import least_squares

    def model_of(th: FloatArray) -> Carima:
        p = 1.0 / (1.0 + np.exp(-th[0]))
        g, z = float(th[1]), float(th[2])
        return Carima(a=(float(-(1.0 + p)), float(p)), b=(g * (1.0 - z), g * z))

    def sim(m: Carima) -> FloatArray:
        out = np.zeros(u.size)
        for t in range(2, u.size):
            out[t] = (
                -m.a[0] * out[t - 1] - m.a[1] * out[t - 2] + m.b[0] * u[t - 1] + m.b[1] * u[t - 2]
            )
        return out

    def resid(th: FloatArray) -> FloatArray:
        r: FloatArray = sim(model_of(th)) + th[3] - (y - y[0])
        return r

    best = None
    for p0 in (0.3, 0.6, 0.85):
        r = least_squares(resid, np.array([np.log(p0 / (1 - p0)), 0.005, 0.3, 0.0]), max_nfev=3000)
        if best is None or r.cost < best.cost:
            best = r
    assert best is not None
    return model_of(best.x)


def identify_rate(
    model: RobotModel | None = None,
    seed: int = IDENTIFICATION_SEED,
    period: float = 0.6,
    cycles: int = 12,
    ts: float = 0.04,
    rate_hz: float = 200.0,
) -> dict[str, Any]:
    """Identify the rate-form plant (joint command -> angle, with its integrator) per joint."""
    from controller.control.rate_form import RateFormController
    from controller.validation.twin import twin_factory

    model = model or default_robot()
    factory = twin_factory(model, seed, "passive", 80.0)
    q0 = np.array([units.deg(-45.0), units.deg(60.0)])
    out: dict[str, Any] = {"seed": seed, "ts_s": ts, "input": "joint valve command"}
    duration = SETTLE + period * 2 * cycles
    for joint, name, amp in ((0, "shoulder", 0.25), (1, "elbow", 0.2)):
        ref0 = step_reference(q0, joint, 0.0, rate_hz, settle=duration, hold=0.0, back=False)
        ref = Reference("identify", ref0.t, ref0.q, ref0.qd, ref0.qdd)
        law = _RateStepLaw(joint, amp, period)
        ctrl = RateFormController(
            model, law, profile_for(model, 80.0), feedforward=False, e_deadband=0.0
        )
        plant = factory(q0)
        try:
            rec = run_reference(plant.hardware, ctrl, ref, rate_hz, plant.true_angles)
        finally:
            plant.close()
        k = max(1, round(ts * rate_hz))
        i0 = round(SETTLE * rate_hz)
        y = rec.q_true[i0::k, joint]
        u = np.asarray(law.log)[i0::k]
        m = min(y.size, u.size)
        fit = fit_integrating(u[:m], y[:m])
        out[name] = {
            "a": list(fit.a),
            "b": list(fit.b),
            "rate_deg_s_per_unit": units.to_deg(sum(fit.b) / (1.0 + fit.a[1]) / ts),
        }
    return out


def module_text(res: dict[str, Any]) -> str:
    """The coefficient lines for controller/control/gpc_models.py."""

    def c(d: dict[str, Any]) -> str:
        a = ", ".join(f"{v:.6g}" for v in d["a"])
        b = ", ".join(f"{v:.6g}" for v in d["b"])
        return f"Carima(a=({a}), b=({b}))"

    return f"_SHOULDER = {c(res['shoulder'])}\n_ELBOW = {c(res['elbow'])}\n"


def main() -> None:  # pragma: no cover - CLI
    ap = argparse.ArgumentParser(description="Identify the GPC models on a twin step test.")
    ap.add_argument("--seed", type=int, default=IDENTIFICATION_SEED)
    ap.add_argument("--write", action="store_true", help="also print the module lines")
    ap.add_argument("--rate", action="store_true", help="identify the rate-form plant")
    args = ap.parse_args()
    res = identify_rate(seed=args.seed) if args.rate else identify(seed=args.seed)
    print(json.dumps(res, indent=2))
    if args.write:
        print(module_text(res))


if __name__ == "__main__":  # pragma: no cover
    main()
