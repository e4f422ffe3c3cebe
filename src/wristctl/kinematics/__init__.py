"""Tendon-space kinematics: motor positions ↔ rest lengths ↔ palm orientation and stiffness."""

from wristctl.kinematics.actuation import ActuationMap
from wristctl.kinematics.constraints import Limits, load_motor_limits
from wristctl.kinematics.exact import StiffnessRange
from wristctl.kinematics.forward import forward, tilt_motor_jacobian
from wristctl.kinematics.inverse import METHODS, IKResult, InverseKinematics
from wristctl.kinematics.table import KinematicsTable, TableResolution
from wristctl.kinematics.targets import (
    OrientationTarget,
    StiffnessTarget,
    TwistError,
    orientation_from_quaternion,
    orientation_from_tilt,
)

__all__ = [
    "METHODS",
    "ActuationMap",
    "IKResult",
    "InverseKinematics",
    "KinematicsTable",
    "Limits",
    "OrientationTarget",
    "StiffnessRange",
    "StiffnessTarget",
    "TableResolution",
    "TwistError",
    "forward",
    "load_motor_limits",
    "orientation_from_quaternion",
    "orientation_from_tilt",
    "tilt_motor_jacobian",
]
