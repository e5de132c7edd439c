"""Kinematics of the 2-link sagittal-plane arm: pure numpy, no I/O."""

from controller.kinematics.errors import JointLimitError, KinematicsError, UnreachableError
from controller.kinematics.planar import (
    IKBatch,
    fk,
    fk_batch,
    ik,
    ik_batch,
    ik_both,
    jacobian,
    jacobian_batch,
)
from controller.kinematics.statics import (
    EnvelopePoint,
    TorqueEnvelope,
    actuator_torque_capacity,
    gravity_torques,
    joint_grid,
    joint_torques,
    muscle_requirements,
    torque_envelope,
)
from controller.kinematics.workspace import (
    WorkspaceBBox,
    manipulability,
    point_in_workspace,
    sample_workspace,
    singularity_distance,
    workspace_bbox,
    workspace_boundary,
)

__all__ = [
    "EnvelopePoint",
    "IKBatch",
    "JointLimitError",
    "KinematicsError",
    "TorqueEnvelope",
    "UnreachableError",
    "WorkspaceBBox",
    "actuator_torque_capacity",
    "fk",
    "fk_batch",
    "gravity_torques",
    "ik",
    "ik_batch",
    "ik_both",
    "jacobian",
    "jacobian_batch",
    "joint_grid",
    "joint_torques",
    "manipulability",
    "muscle_requirements",
    "point_in_workspace",
    "sample_workspace",
    "singularity_distance",
    "torque_envelope",
    "workspace_bbox",
    "workspace_boundary",
]
