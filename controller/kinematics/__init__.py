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

__all__ = [
    "IKBatch",
    "JointLimitError",
    "KinematicsError",
    "UnreachableError",
    "fk",
    "fk_batch",
    "ik",
    "ik_batch",
    "ik_both",
    "jacobian",
    "jacobian_batch",
]
