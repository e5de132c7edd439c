"""Typed trajectory errors. They subclass ValueError and say what was wrong with which value."""

from __future__ import annotations

__all__ = ["TrajectoryError"]


class TrajectoryError(ValueError):
    """The geometry of a trajectory cannot be built (for example an ADL preset whose start and
    end coincide inside a very narrow range of motion, or a path with no reachable sample).

    ``field`` names the spec field at fault when there is one (dotted, like pydantic's loc).
    Problems a trajectory can still be drawn with (a region outside the patient's range of
    motion, too close to a singularity...) are not raised: they are reported by
    :func:`controller.trajectory.check_feasibility`.
    """

    def __init__(self, message: str, field: str = "") -> None:
        self.field = field
        super().__init__(f"{field}: {message}" if field else message)
