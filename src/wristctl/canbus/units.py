"""Joint units ↔ motor units: the function spelling of the ``MotorSpec`` methods.

The conversions live on :class:`~wristctl.config.motors.MotorSpec`
(:meth:`~wristctl.config.motors.MotorSpec.turns_from_joint` and its siblings), where
the transmission they describe is; these functions only call them, so the CAN layer
needs nothing from the configuration package at import time.

Joint units (the driver's API): rad at the capstan for M1, M2; m of nut travel for
M3.  Motor units (the wire): turns [rev] and rev/s for ODrive, rad and rad/s at the
motor output for MIT (``rad = 2π · turns``), torque in N·m at the motor.

With ``k = turns_per_joint_unit`` (``gear_ratio / 2π`` for a capstan,
``1 / lead_m_per_rev`` for the screw) and ``s = sign`` (±1)::

    turns       = s · k · joint + zero_offset_turns
    joint       = s · (turns − zero_offset_turns) / k
    turns/s     = s · k · joint_velocity
    τ_motor     = s · effort / (2π · k)

``effort`` is N·m at the capstan or N on the nut; the torque relation is the ideal,
lossless one (power in = power out).  All functions accept scalars or numpy arrays.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    from wristctl.config.motors import MotorSpec

TWO_PI = 2.0 * math.pi


def motor_turns_from_joint(motor: MotorSpec, joint: ArrayLike) -> float | np.ndarray:
    """Motor position [turns] of joint position ``joint`` [rad or m]."""
    return motor.turns_from_joint(joint)


def joint_from_motor_turns(motor: MotorSpec, turns: ArrayLike) -> float | np.ndarray:
    """Joint position [rad or m] of motor position ``turns``."""
    return motor.joint_from_turns(turns)


def motor_turns_s_from_joint_velocity(motor: MotorSpec, velocity: ArrayLike) -> float | np.ndarray:
    """Motor velocity [rev/s] of joint velocity [rad/s or m/s] (the offset drops out)."""
    return motor.turns_s_from_joint_velocity(velocity)


def joint_velocity_from_motor_turns_s(motor: MotorSpec, turns_s: ArrayLike) -> float | np.ndarray:
    """Joint velocity [rad/s or m/s] of motor velocity [rev/s]."""
    return motor.joint_velocity_from_turns_s(turns_s)


def motor_torque_from_joint_effort(motor: MotorSpec, effort: ArrayLike) -> float | np.ndarray:
    """Motor torque [N·m] that balances joint effort [N·m at the capstan or N]."""
    return motor.torque_from_effort(effort)


def joint_effort_from_motor_torque(motor: MotorSpec, torque_Nm: ArrayLike) -> float | np.ndarray:
    """Joint effort [N·m at the capstan or N on the nut] of motor torque [N·m]."""
    return motor.effort_from_torque(torque_Nm)
