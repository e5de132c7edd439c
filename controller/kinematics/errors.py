"""Typed kinematic errors. They subclass ValueError and say what was wrong with which value."""

from __future__ import annotations

__all__ = ["JointLimitError", "KinematicsError", "UnreachableError"]


class KinematicsError(ValueError):
    """Base class for kinematic failures."""


class UnreachableError(KinematicsError):
    """The target is outside the annulus the two links can reach.

    ``distance`` is the target's distance from the shoulder axis, ``r_min``/``r_max`` the reachable
    radii and ``by`` how far outside the annulus the target is (m, > 0).
    """

    def __init__(self, x: float, y: float, distance: float, r_min: float, r_max: float) -> None:
        self.x, self.y, self.distance = x, y, distance
        self.r_min, self.r_max = r_min, r_max
        self.by = distance - r_max if distance > r_max else r_min - distance
        side = "beyond the reach" if distance > r_max else "inside the inner dead zone"
        super().__init__(
            f"target ({x * 1e3:.1f}, {y * 1e3:.1f}) mm is {side}: distance {distance * 1e3:.1f} mm,"
            f" reachable {r_min * 1e3:.1f}..{r_max * 1e3:.1f} mm (off by {self.by * 1e3:.2f} mm)"
        )


class JointLimitError(KinematicsError):
    """Every IK solution of a reachable target violates a joint limit.

    ``joint`` names the limit ("shoulder" or "elbow"), ``value`` is the angle the best solution
    needs, ``limit`` the violated bound and ``by`` the excess (all rad, ``by`` > 0).
    """

    def __init__(self, joint: str, value: float, limit: float, bound: str) -> None:
        import math

        self.joint, self.value, self.limit, self.bound = joint, value, limit, bound
        self.by = abs(value - limit)
        super().__init__(
            f"target needs {joint} = {math.degrees(value):.2f} deg, beyond its {bound} limit"
            f" {math.degrees(limit):.2f} deg by {math.degrees(self.by):.2f} deg"
        )
