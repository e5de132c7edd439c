"""Exercise trajectories: specification, time parameterisation and feasibility. Pure numpy and
pydantic, no I/O.

    spec = ExerciseSpec(path=Circle(centre=(0.45, 0.0), radius=0.15), timing=TimingSpec())
    planned = plan(spec, None, model, envelope)        # PlannedTrajectory
    report = check_feasibility(planned, model, envelope, profile)
    refs = planned.sample(100.0)                        # JointSamples: t, q, qd, qdd, p, ...
"""

from controller.trajectory.errors import TrajectoryError
from controller.trajectory.feasibility import (
    FeasibilityReport,
    Violation,
    ViolationKind,
    check_feasibility,
)
from controller.trajectory.spec import (
    ADL_PRESETS,
    MAX_WAYPOINTS,
    Adl,
    AdlPreset,
    Arc,
    Circle,
    ExerciseSpec,
    JointMinJerk,
    JointStep,
    JointWaypoints,
    Line,
    PathSpec,
    Polyline,
    Spline,
    TimingSpec,
    parse_path,
)
from controller.trajectory.timing import (
    JointSamples,
    JointState,
    Limits,
    PlannedTrajectory,
    effective_limits,
    plan,
)

__all__ = [
    "ADL_PRESETS",
    "MAX_WAYPOINTS",
    "Adl",
    "AdlPreset",
    "Arc",
    "Circle",
    "ExerciseSpec",
    "FeasibilityReport",
    "JointMinJerk",
    "JointSamples",
    "JointState",
    "JointStep",
    "JointWaypoints",
    "Limits",
    "Line",
    "PathSpec",
    "PlannedTrajectory",
    "Polyline",
    "Spline",
    "TimingSpec",
    "TrajectoryError",
    "Violation",
    "ViolationKind",
    "check_feasibility",
    "effective_limits",
    "parse_path",
    "plan",
]
