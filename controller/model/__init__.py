"""Robot parameters (from versioned config files), the patient's envelope, and units."""

from controller.model.params import (
    DEFAULT_ROBOT_FILE,
    ConfigError,
    JointLimits,
    MuscleSpec,
    RobotModel,
    default_robot,
    load_robot,
    robot_from_dict,
)
from controller.model.patient import PatientEnvelope, PatientProfile

__all__ = [
    "DEFAULT_ROBOT_FILE",
    "ConfigError",
    "JointLimits",
    "MuscleSpec",
    "PatientEnvelope",
    "PatientProfile",
    "RobotModel",
    "default_robot",
    "load_robot",
    "robot_from_dict",
]
