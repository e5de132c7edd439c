"""Forward and inverse kinematics and the Jacobian of the 2-link sagittal-plane arm.

Frame (docs/conventions.md): origin on the shoulder axis, x forward, y up, metres.
q = (theta1, theta2) in rad: theta1 is the ABSOLUTE angle of link 1 from the +x axis (positive
counter-clockwise seen from the patient's right, i.e. flexion lifts the arm), theta2 is the
RELATIVE angle of link 2 from link 1 (0 = straight arm, positive = elbow flexion).

    x = L1 cos(theta1) + L2 cos(theta1 + theta2)        (paper eq. 6)
    y = L1 sin(theta1) + L2 sin(theta1 + theta2)

IK uses atan2 on both joints (not the paper's eq. 8 square root, which loses the sign of
theta1). Each target has two elbow branches, theta2 = +acos(c) and -acos(c); the one inside the
joint limits is returned.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from controller.kinematics.errors import JointLimitError, KinematicsError, UnreachableError
from controller.model.params import RobotModel

__all__ = [
    "IKBatch",
    "fk",
    "fk_batch",
    "ik",
    "ik_batch",
    "ik_both",
    "jacobian",
    "jacobian_batch",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

# Tolerance for targets a hair outside the annulus (rounding of FK outputs), m.
_REACH_EPS = 1e-12
# Tolerance on joint limits for targets produced by FK at a limit, rad.
_LIMIT_EPS = 1e-9


def fk(q1: float, q2: float, l1: float, l2: float) -> tuple[float, float]:
    """Handle position (x, y) in m for joint angles q1, q2 in rad. Scalar fast path."""
    a = q1 + q2
    return (l1 * math.cos(q1) + l2 * math.cos(a), l1 * math.sin(q1) + l2 * math.sin(a))


def fk_batch(q: FloatArray, l1: float, l2: float) -> FloatArray:
    """Handle positions, shape (N, 2) m, for joint angles ``q`` of shape (N, 2) rad."""
    q = np.asarray(q, dtype=np.float64)
    q1 = q[..., 0]
    a = q1 + q[..., 1]
    out = np.empty(q.shape, dtype=np.float64)
    out[..., 0] = l1 * np.cos(q1) + l2 * np.cos(a)
    out[..., 1] = l1 * np.sin(q1) + l2 * np.sin(a)
    return out


def _wrap(angle: float) -> float:
    """Wrap to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def ik_both(
    x: float, y: float, l1: float, l2: float
) -> tuple[tuple[float, float], tuple[float, float]]:
    """Both IK solutions ((q1, q2) with q2 >= 0, (q1, q2) with q2 <= 0), rad.

    Raises :class:`UnreachableError` when the target is outside the reachable annulus.
    """
    r2 = x * x + y * y
    r_max = l1 + l2
    r_min = abs(l1 - l2)
    c = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if c > 1.0 or c < -1.0:
        r = math.sqrt(r2)
        if r > r_max + _REACH_EPS or r < r_min - _REACH_EPS:
            raise UnreachableError(x, y, r, r_min, r_max)
        c = 1.0 if c > 1.0 else -1.0
    s = math.sqrt(max(0.0, 1.0 - c * c))
    base = math.atan2(y, x)
    q2p = math.atan2(s, c)
    q1p = _wrap(base - math.atan2(l2 * s, l1 + l2 * c))
    q1n = _wrap(base + math.atan2(l2 * s, l1 + l2 * c))
    return (q1p, q2p), (q1n, -q2p)


def _violation(
    q1: float, q2: float, model: RobotModel
) -> tuple[str, float, float, str, float, float] | None:
    """(joint, value, limit, bound, excess, total excess) of the worst violated limit, or
    None. ``total excess`` sums both joints' excesses (the L1 distance of q from the joint
    rectangle), used to pick the branch to report."""
    worst: tuple[str, float, float, str, float] | None = None
    total = 0.0
    for name, v, lim in (("shoulder", q1, model.shoulder), ("elbow", q2, model.elbow)):
        if v < lim.lower - _LIMIT_EPS:
            ex = lim.lower - v
            total += ex
            if worst is None or ex > worst[4]:
                worst = (name, v, lim.lower, "lower", ex)
        elif v > lim.upper + _LIMIT_EPS:
            ex = v - lim.upper
            total += ex
            if worst is None or ex > worst[4]:
                worst = (name, v, lim.upper, "upper", ex)
    return None if worst is None else (*worst, total)


def ik(x: float, y: float, model: RobotModel) -> tuple[float, float]:
    """Joint angles (q1, q2) in rad that put the handle at (x, y) m, inside the joint limits.

    Tries both elbow branches and returns the one inside the limits (the positive-elbow one
    first, which is the only one for this robot's 0..160 deg elbow except at q2 = 0).

    Raises :class:`KinematicsError` for a non-finite target, :class:`UnreachableError` for
    targets outside the annulus and
    :class:`JointLimitError` when both branches violate a limit: it reports the branch whose
    summed excess over both joints is smaller, naming that branch's worst joint, the limit and
    the excess.
    """
    # Fast path (the common case, about 3x cheaper than the general one): a target strictly
    # inside the annulus whose q2 >= 0 solution is strictly inside the limits. Same formulas as
    # ik_both; anything else falls through to the general path.
    l1 = model.l1
    l2 = model.l2
    c = (x * x + y * y - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    if -1.0 <= c <= 1.0:
        s = math.sqrt(1.0 - c * c)
        q2 = math.atan2(s, c)
        q1 = math.atan2(y, x) - math.atan2(l2 * s, l1 + l2 * c)
        if q1 < -math.pi:
            q1 += 2.0 * math.pi
        sh = model.shoulder
        el = model.elbow
        if sh.lower <= q1 <= sh.upper and el.lower <= q2 <= el.upper:
            return (q1, q2)
    return _ik_general(x, y, model)


def _ik_general(x: float, y: float, model: RobotModel) -> tuple[float, float]:
    """:func:`ik` for every case: both branches, limit tolerance, clamping, typed errors."""
    if not (math.isfinite(x) and math.isfinite(y)):
        raise KinematicsError(f"target ({x!r}, {y!r}) m must be finite")
    sol_p, sol_n = ik_both(x, y, model.l1, model.l2)
    vp = _violation(sol_p[0], sol_p[1], model)
    if vp is None:
        return _clamp(sol_p, model)
    vn = _violation(sol_n[0], sol_n[1], model)
    if vn is None:
        return _clamp(sol_n, model)
    # Report the branch nearest the joint rectangle (smallest summed excess), naming its worst
    # joint: for this robot that is the q2 >= 0 branch unless the elbow is far out.
    joint, value, limit, bound, _, _ = vp if vp[5] <= vn[5] else vn
    raise JointLimitError(joint, value, limit, bound)


def _clamp(q: tuple[float, float], model: RobotModel) -> tuple[float, float]:
    """Clamp solutions that are within _LIMIT_EPS outside a limit onto it."""
    return (
        min(max(q[0], model.shoulder.lower), model.shoulder.upper),
        min(max(q[1], model.elbow.lower), model.elbow.upper),
    )


@dataclass(frozen=True, slots=True)
class IKBatch:
    """Result of :func:`ik_batch` for N targets.

    q: (N, 2) rad, the chosen solution (NaN where none exists);
    reachable: (N,) target inside the annulus; within_limits: (N,) a solution inside the joint
    limits exists; branch: (N,) +1 for the q2 >= 0 branch, -1 for the other, 0 for none.
    """

    q: FloatArray
    reachable: BoolArray
    within_limits: BoolArray
    branch: npt.NDArray[np.int8]

    @property
    def ok(self) -> BoolArray:
        return self.reachable & self.within_limits


def ik_batch(p: FloatArray, model: RobotModel) -> IKBatch:
    """Vectorised IK for targets ``p`` of shape (N, 2) m. Never raises for bad targets: the
    masks of :class:`IKBatch` say which targets have a valid solution."""
    p = np.asarray(p, dtype=np.float64)
    x = p[..., 0]
    y = p[..., 1]
    l1, l2 = model.l1, model.l2
    r2 = x * x + y * y
    c = (r2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2)
    r_max = l1 + l2 + _REACH_EPS
    r_min = max(abs(l1 - l2) - _REACH_EPS, 0.0)
    reachable = (r2 <= r_max * r_max) & (r2 >= r_min * r_min)
    c = np.clip(c, -1.0, 1.0)
    s = np.sqrt(1.0 - c * c)
    base = np.arctan2(y, x)
    q2 = np.arctan2(s, c)
    off = np.arctan2(l2 * s, l1 + l2 * c)
    # base in [-pi, pi], off in [0, pi]: one conditional 2 pi shift wraps to [-pi, pi]
    # (cheaper than np.mod; identical to the scalar ik's wrap).
    q1p = base - off
    q1p += np.where(q1p < -math.pi, 2.0 * math.pi, 0.0)
    lo = model.q_min - _LIMIT_EPS
    hi = model.q_max + _LIMIT_EPS
    okp = (q1p >= lo[0]) & (q1p <= hi[0]) & (q2 >= lo[1]) & (q2 <= hi[1])
    usep = reachable & okp
    q = np.empty(p.shape, dtype=np.float64)
    q[..., 0] = q1p
    q[..., 1] = q2
    rest = reachable & ~okp
    if rest.any():  # the q2 <= 0 branch, only where the first one failed
        q1n = base + off
        q1n -= np.where(q1n > math.pi, 2.0 * math.pi, 0.0)
        okn = (q1n >= lo[0]) & (q1n <= hi[0]) & (-q2 >= lo[1]) & (-q2 <= hi[1])
        usen = rest & okn
        q[..., 0] = np.where(usen, q1n, q[..., 0])
        q[..., 1] = np.where(usen, -q2, q[..., 1])
    else:
        usen = np.zeros_like(usep)
    q[~(usep | usen)] = np.nan
    np.clip(q, model.q_min, model.q_max, out=q)
    branch = usep.astype(np.int8) - usen.astype(np.int8)
    return IKBatch(q=q, reachable=reachable, within_limits=usep | usen, branch=branch)


def jacobian(q1: float, q2: float, l1: float, l2: float) -> FloatArray:
    """d(x, y)/d(q1, q2), shape (2, 2), m/rad."""
    a = q1 + q2
    s1, c1, sa, ca = math.sin(q1), math.cos(q1), math.sin(a), math.cos(a)
    return np.array(
        [[-l1 * s1 - l2 * sa, -l2 * sa], [l1 * c1 + l2 * ca, l2 * ca]], dtype=np.float64
    )


def jacobian_batch(q: FloatArray, l1: float, l2: float) -> FloatArray:
    """Jacobians for q of shape (N, 2) rad, result (N, 2, 2) m/rad."""
    q = np.asarray(q, dtype=np.float64)
    q1 = q[..., 0]
    a = q1 + q[..., 1]
    s1, c1, sa, ca = np.sin(q1), np.cos(q1), np.sin(a), np.cos(a)
    out = np.empty((*q.shape[:-1], 2, 2), dtype=np.float64)
    out[..., 0, 0] = -l1 * s1 - l2 * sa
    out[..., 0, 1] = -l2 * sa
    out[..., 1, 0] = l1 * c1 + l2 * ca
    out[..., 1, 1] = l2 * ca
    return out
