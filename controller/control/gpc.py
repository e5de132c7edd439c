"""Generalized Predictive Control (Clarke, Mohtadi & Tuffs 1987) per joint, with RLS.

The paper's named future work. Each joint is modelled as a CARIMA system sampled every
``ts`` seconds (a multiple of the loop period; the output is held in between)::

    A(z^-1) y(t) = B(z^-1) u(t - 1) + xi(t) / Delta,    Delta = 1 - z^-1

y: joint angle (rad), u: the feedback torque (N m) entering the torque cascade
(:mod:`controller.control.cascade`; feed-forward, muscle model and inner pressure loop make the
plant seen by the GPC close to linear: inertia + residual stiffness + the pressure lag). The
Delta in the noise model gives integral action (offset-free tracking of gravity/model errors).

Control law (unconstrained, receding horizon): predictions y_hat = f + G du over k = N1..N2,
control moves du over Nu steps, cost sum (y_hat - w)^2 + lambda sum du^2, so

    du = (G^T G + lambda I)^-1 G^T (w - f),   apply the first move.

G holds the step-response coefficients g_1.. of z^-1 B / A; f is the free response: the
incremental model simulated forward with zero future moves from the stored past. w is the
reference extrapolated from (q_ref, qd_ref, qdd_ref). The applied u is clipped to +-u_max and the
stored past move is the CLIPPED one (so the predictor never winds up).

Model: fixed coefficients (identified offline with :func:`fit_arx` from a step/PRBS test on a
twin with a different seed than the validation plant) and, optionally, adapted online by
:class:`Rls` (recursive least squares with forgetting on the differenced data, A Delta y =
B Delta u, so constant offsets do not bias the estimate).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.control.base import ControlInput
from controller.control.cascade import TorqueLaw
from controller.control.rate_form import RateLaw

__all__ = [
    "Carima",
    "GpcDesign",
    "GpcJoint",
    "GpcLaw",
    "GpcRateLaw",
    "Rls",
    "fit_arx",
    "step_response",
]

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class Carima:
    """A = 1 + a[0] z^-1 + ..., B = b[0] + b[1] z^-1 + ... (input delayed one sample)."""

    a: tuple[float, ...]
    b: tuple[float, ...]

    def __post_init__(self) -> None:
        if not self.a or not self.b:
            raise ValueError("CARIMA model needs at least one a and one b coefficient")
        if not all(math.isfinite(x) for x in (*self.a, *self.b)):
            raise ValueError(f"CARIMA coefficients must be finite: a={self.a}, b={self.b}")

    @property
    def a_tilde(self) -> FloatArray:
        """Coefficients 1.. of Delta A (length na + 1)."""
        a = np.concatenate(([1.0], np.asarray(self.a)))
        at = np.convolve(a, [1.0, -1.0])
        return at[1:]

    @property
    def dc_gain(self) -> float:
        """Static gain B(1) / A(1) (rad per N m); inf for an integrating model."""
        den = 1.0 + sum(self.a)
        return sum(self.b) / den if abs(den) > 1e-12 else math.inf

    def to_vector(self) -> FloatArray:
        return np.concatenate((np.asarray(self.a), np.asarray(self.b)))

    @classmethod
    def from_vector(cls, theta: FloatArray, na: int) -> Carima:
        return cls(tuple(float(x) for x in theta[:na]), tuple(float(x) for x in theta[na:]))


def step_response(model: Carima, n: int) -> FloatArray:
    """g_1 .. g_n: response of y to a unit step of u applied at t = 0, for y(0) = 0."""
    na, nb = len(model.a), len(model.b)
    y = np.zeros(n + 1)
    for t in range(1, n + 1):
        acc = 0.0
        for i in range(1, na + 1):
            if t - i >= 0:
                acc -= model.a[i - 1] * y[t - i]
        for j in range(nb):
            if t - 1 - j >= 0:
                acc += model.b[j]  # u(t - 1 - j) = 1 for t - 1 - j >= 0
        y[t] = acc
    return y[1:]


def fit_arx(u: FloatArray, y: FloatArray, na: int, nb: int) -> Carima:
    """Least-squares CARIMA/ARX fit on the differenced data: A Delta y(t) = B Delta u(t - 1).

    u, y: equally sampled (N,) arrays (N m and rad). Raises ValueError when the data cannot
    determine the na + nb parameters (too short or not exciting)."""
    u = np.asarray(u, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if u.shape != y.shape or u.ndim != 1:
        raise ValueError(f"u and y must be 1-D of the same length, got {u.shape}, {y.shape}")
    du, dy = np.diff(u), np.diff(y)
    start = max(na, nb)
    rows = []
    rhs = []
    for t in range(start, len(dy)):
        phi = [-dy[t - i] for i in range(1, na + 1)] + [du[t - 1 - j] for j in range(nb)]
        rows.append(phi)
        rhs.append(dy[t])
    n_par = na + nb
    if len(rows) < 3 * n_par:
        raise ValueError(f"need at least {3 * n_par + start + 1} samples to fit, got {len(u)}")
    phi_m = np.asarray(rows)
    if np.linalg.matrix_rank(phi_m) < n_par:
        raise ValueError("identification data are not exciting enough (rank-deficient)")
    theta, *_ = np.linalg.lstsq(phi_m, np.asarray(rhs), rcond=None)
    return Carima.from_vector(theta, na)


class Rls:
    """Recursive least squares with exponential forgetting: y = phi^T theta + e.

    forgetting in (0, 1]; p0 the initial covariance scale. The covariance trace is bounded by
    ``p_max`` (covariance reset guard against wind-up under poor excitation)."""

    def __init__(
        self, theta0: FloatArray, forgetting: float = 0.995, p0: float = 1e2, p_max: float = 1e4
    ) -> None:
        if not 0.0 < forgetting <= 1.0:
            raise ValueError(f"forgetting must be in (0, 1], got {forgetting!r}")
        self.theta = np.array(theta0, dtype=np.float64)
        n = self.theta.size
        self.P = np.eye(n) * p0
        self.lam = forgetting
        self.p_max = p_max

    def update(self, phi: FloatArray, y: float) -> float:
        """Absorb one sample; returns the a-priori prediction error."""
        phi = np.asarray(phi, dtype=np.float64)
        err = float(y - phi @ self.theta)
        pphi = self.P @ phi
        den = self.lam + float(phi @ pphi)
        k = pphi / den
        self.theta = self.theta + k * err
        self.P = (self.P - np.outer(k, pphi)) / self.lam
        tr = float(np.trace(self.P))
        if tr > self.p_max:
            self.P *= self.p_max / tr
        return err


@dataclass(frozen=True, slots=True)
class GpcDesign:
    """Horizons (in GPC samples), move weight (per (N m)^2) and output limit (N m)."""

    n1: int = 1
    n2: int = 25
    nu: int = 3
    lam: float = 1e-4
    u_max: float = 30.0

    def __post_init__(self) -> None:
        if not (1 <= self.n1 <= self.n2 and 1 <= self.nu <= self.n2):
            raise ValueError(f"need 1 <= n1 <= n2 and 1 <= nu <= n2, got {self}")
        if not (self.lam >= 0.0 and self.u_max > 0.0):
            raise ValueError(f"lam must be >= 0 and u_max > 0, got {self}")


class GpcJoint:
    """GPC of one joint: call :meth:`step` every GPC sample with the measured angle."""

    def __init__(
        self, model: Carima, design: GpcDesign, adapt: bool = False, forgetting: float = 0.995
    ) -> None:
        self.design = design
        self.na, self.nb = len(model.a), len(model.b)
        self.model = model
        self.adapt = adapt
        self.rls = Rls(model.to_vector(), forgetting=forgetting, p0=1e-2) if adapt else None
        self._gain_cache: FloatArray | None = None
        self.reset()

    def reset(self, y0: float = 0.0) -> None:
        n = max(self.na + 2, self.nb + 2)
        self.ys: deque[float] = deque([y0] * n, maxlen=n)  # ys[0] newest
        self.dus: deque[float] = deque([0.0] * n, maxlen=n)
        self.u = 0.0
        self._primed = False

    def _gains(self) -> FloatArray:
        """First row of (G^T G + lam I)^-1 G^T, shape (N2 - N1 + 1,)."""
        if self._gain_cache is not None:
            return self._gain_cache
        d = self.design
        g = step_response(self.model, d.n2)
        rows = d.n2 - d.n1 + 1
        gm = np.zeros((rows, d.nu))
        for r in range(rows):
            k = d.n1 + r  # prediction step
            for m in range(d.nu):
                if k - m >= 1:
                    gm[r, m] = g[k - m - 1]
        h = gm.T @ gm + d.lam * np.eye(d.nu)
        kmat = np.linalg.solve(h, gm.T)
        self._gain_cache = kmat[0]
        return self._gain_cache

    def free_response(self) -> FloatArray:
        """y(t + k), k = 1..N2, with all future moves zero."""
        at = self.model.a_tilde
        b = self.model.b
        n2 = self.design.n2
        ypast = list(self.ys)  # newest first: y(t), y(t-1), ...
        dupast = list(self.dus)  # du(t-1), du(t-2), ...
        out = np.empty(n2)
        for k in range(1, n2 + 1):
            acc = 0.0
            for i, ai in enumerate(at, start=1):
                idx = k - i  # y(t + k - i): future if idx >= 1
                acc -= ai * (out[idx - 1] if idx >= 1 else ypast[-idx])
            for j, bj in enumerate(b):
                idx = k - 1 - j  # du(t + idx)
                if idx < 0:
                    acc += bj * dupast[-idx - 1]
            out[k - 1] = acc
        return out

    def _rls_update(self, y: float) -> None:
        if self.rls is None or not self._primed:
            return
        ys, dus = list(self.ys), list(self.dus)
        dy = y - ys[0]
        phi = [-(ys[i] - ys[i + 1]) for i in range(self.na)] + [dus[j] for j in range(self.nb)]
        self.rls.update(np.asarray(phi), dy)
        th = self.rls.theta
        new = Carima.from_vector(th, self.na)
        # Guard: keep the model only if its input gain keeps the sign of the offline one.
        if np.sum(new.b) * np.sum(self.model.b) > 0.0:
            self.model = new
            self._gain_cache = None

    def step(self, y: float, w: FloatArray, lag: float = 0.0) -> float:
        """New control output u (N m) for the measured y (rad) and the reference trajectory
        w (N2,) rad at t + 1 .. t + N2. ``lag`` (N m): how far the actuator lags behind the
        previous output; a move that would push further in that direction is not made
        (the predictor is told the move was zero, so it does not wind up)."""
        if not self._primed:
            self.reset(y)
        self._rls_update(y)
        self.ys.appendleft(y)
        d = self.design
        f = self.free_response()
        k = self._gains()
        du = float(k @ (w[d.n1 - 1 : d.n2] - f[d.n1 - 1 : d.n2]))
        if du * lag > 0.0:
            du = 0.0
        u_new = min(max(self.u + du, -d.u_max), d.u_max)
        self.dus.appendleft(u_new - self.u)
        self.u = u_new
        self._primed = True
        return u_new


class GpcLaw(TorqueLaw):
    """Two GpcJoints at a decimated rate; the output torque is held between GPC samples."""

    def __init__(
        self,
        shoulder: Carima,
        elbow: Carima,
        design_shoulder: GpcDesign,
        design_elbow: GpcDesign,
        ts: float = 0.04,
        adapt: bool = False,
        lag_band: tuple[float, float] = (2.0, 0.5),
    ) -> None:
        if not ts > 0.0:
            raise ValueError(f"GPC sample time ts must be > 0 s, got {ts!r}")
        self.ts = ts
        self.lag_band = lag_band
        self._lag = np.zeros(2)
        self.joints = (
            GpcJoint(shoulder, design_shoulder, adapt),
            GpcJoint(elbow, design_elbow, adapt),
        )
        self._t_next = -math.inf
        self._out = np.zeros(2)

    def reset(self) -> None:
        for j in self.joints:
            j._primed = False
        self._t_next = -math.inf
        self._out = np.zeros(2)

    def torque(self, inp: ControlInput, e: FloatArray, ed: FloatArray) -> FloatArray:
        if inp.t + 1e-9 < self._t_next:
            return self._out
        self._t_next = inp.t + self.ts - 1e-9 if math.isfinite(self._t_next) else inp.t + self.ts
        for j, g in enumerate(self.joints):
            k = np.arange(1, g.design.n2 + 1) * self.ts
            w = inp.q_ref[j] + inp.qd_ref[j] * k + 0.5 * inp.qdd_ref[j] * k * k
            lag = float(self._lag[j]) if abs(self._lag[j]) > self.lag_band[j] else 0.0
            self._out[j] = g.step(float(inp.q[j]), w, lag)
        return self._out.copy()

    def saturated(self, excess: FloatArray) -> None:
        self._lag = np.asarray(excess, dtype=np.float64).copy()


class GpcRateLaw(RateLaw):
    """GPC on the valve command of the rate form (plant input: the joint command v in [-1, 1],
    flexion couple +v, extension -v; the plant then contains the pressure's integrator).
    Decimated to ``ts`` like :class:`GpcLaw`; satisfies
    :class:`controller.control.rate_form.RateLaw`."""

    def __init__(
        self,
        shoulder: Carima,
        elbow: Carima,
        design_shoulder: GpcDesign,
        design_elbow: GpcDesign,
        ts: float = 0.04,
        adapt: bool = False,
    ) -> None:
        self.inner = GpcLaw(shoulder, elbow, design_shoulder, design_elbow, ts, adapt)

    def reset(self) -> None:
        self.inner.reset()

    def __call__(self, inp: ControlInput) -> FloatArray:
        z = np.zeros(2)
        return self.inner.torque(inp, z, z)
