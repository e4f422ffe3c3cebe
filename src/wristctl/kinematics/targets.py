"""Inverse-kinematics targets: a twist-free palm orientation and a stiffness.

Orientation conventions (README *Conventions*): unit quaternions ``(w, x, y, z)``,
tilt angles ``(rx, ry)`` [rad] are the rotation vector of the swing, twist is the
rotation about the palm's own z axis (swing–twist decomposition).  The joint has no
twist freedom, so a target is reduced to its tilt.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.errors import UnreachableTarget
from wristctl.kinematics.constraints import Constraint
from wristctl.statics.rotations import normalize_quaternion, quaternion_from_tilt, swing_twist

FloatArray = NDArray[np.float64]

DEFAULT_TWIST_TOLERANCE_RAD = math.radians(1.0)
"""Largest twist about z [rad] a quaternion target may carry unless projected."""

QUATERNION_NORM_TOLERANCE = 1e-6
"""Largest ``|‖q‖ − 1|`` accepted for a quaternion target."""


class TwistError(UnreachableTarget):
    """A quaternion target carries more twist about z than the joint allows.

    ``constraint`` is :attr:`Constraint.TWIST` (``"twist"``); ``nearest`` is the
    nearest twist-free quaternion ``(w, x, y, z)`` (the target's swing).

    Attributes
    ----------
    twist_rad : float
        The twist the target asks for [rad].
    tolerance_rad : float
        The largest twist accepted [rad].
    """

    def __init__(self, twist_rad: float, tolerance_rad: float, nearest: FloatArray) -> None:
        self.twist_rad = twist_rad
        self.tolerance_rad = tolerance_rad
        super().__init__(
            Constraint.TWIST,
            f"the target's twist about z is {math.degrees(twist_rad):.4g} deg "
            f"({twist_rad:.6g} rad), more than the {math.degrees(tolerance_rad):.4g} deg "
            "tolerance; the joint has no twist freedom (pass project_twist=True, or "
            "--project-twist, to drop the twist and aim at the nearest twist-free "
            "orientation)",
            nearest,
        )


@dataclass(frozen=True)
class OrientationTarget:
    """A twist-free orientation target.

    Attributes
    ----------
    tilt : ndarray, shape (2,)
        ``(rx, ry)`` tilt rotation vector [rad].
    requested_quaternion : ndarray, shape (4,)
        What the caller asked for, unit ``(w, x, y, z)`` with ``w ≥ 0`` (including a
        twist within tolerance); orientation errors are measured against it.
    dropped_twist_rad : float
        Twist removed by projection [rad]; 0 when the target was not projected.
    """

    tilt: FloatArray
    requested_quaternion: FloatArray
    dropped_twist_rad: float = 0.0

    @property
    def quaternion(self) -> FloatArray:
        """The twist-free quaternion of :attr:`tilt`."""
        return quaternion_from_tilt(float(self.tilt[0]), float(self.tilt[1]))


def orientation_from_tilt(tilt: ArrayLike) -> OrientationTarget:
    """Target from tilt angles ``(rx, ry)`` [rad].

    Raises
    ------
    ValueError
        Not two finite numbers, or a tilt of π or more (the swing is not unique there).
    """
    t = np.asarray(tilt, dtype=float)
    if t.shape != (2,):
        raise ValueError(f"tilt must be (rx, ry) in rad, shape (2,), got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"tilt must be finite, got {t.tolist()}")
    if float(np.hypot(*t)) >= math.pi:
        raise ValueError(f"tilt magnitude must be < π rad, got {float(np.hypot(*t)):.6g} rad")
    t = t.copy()
    return OrientationTarget(t, quaternion_from_tilt(float(t[0]), float(t[1])))


def orientation_from_quaternion(
    quaternion: ArrayLike,
    *,
    twist_tolerance_rad: float = DEFAULT_TWIST_TOLERANCE_RAD,
    project_twist: bool = False,
) -> OrientationTarget:
    """Target from a unit quaternion ``(w, x, y, z)``.

    Parameters
    ----------
    quaternion : array_like, shape (4,)
        Unit quaternion, scalar first; ``q`` and ``−q`` are the same target.
    twist_tolerance_rad : float
        Largest twist about z [rad] accepted without projection.
    project_twist : bool
        Drop any twist and aim at the nearest twist-free orientation (the swing);
        the dropped twist is reported in :attr:`OrientationTarget.dropped_twist_rad`.

    Raises
    ------
    ValueError
        Wrong shape, non-finite, zero, or not of unit norm (within 1e-6).
    TwistError
        The twist exceeds ``twist_tolerance_rad`` and ``project_twist`` is False.
    """
    if not (math.isfinite(twist_tolerance_rad) and twist_tolerance_rad >= 0.0):
        raise ValueError(f"twist_tolerance_rad must be finite and >= 0, got {twist_tolerance_rad}")
    q = normalize_quaternion(quaternion, atol=QUATERNION_NORM_TOLERANCE)
    tilt, twist = swing_twist(q)
    if float(np.hypot(*tilt)) >= math.pi - 1e-9:
        raise ValueError("the quaternion tilts the palm by π; its tilt direction is undefined")
    if project_twist:
        return OrientationTarget(tilt, quaternion_from_tilt(*tilt), float(twist))
    if abs(twist) > twist_tolerance_rad:
        raise TwistError(float(twist), twist_tolerance_rad, quaternion_from_tilt(*tilt))
    return OrientationTarget(tilt, q, 0.0)


@dataclass(frozen=True)
class StiffnessTarget:
    """A radial-stiffness target: exactly one of ``radial_N_per_m`` and ``level``.

    Attributes
    ----------
    radial_N_per_m : float or None
        Radial stiffness at the palm origin [N/m] (README *Conventions*).
    level : float or None
        In [0, 1] over the range reachable at the target orientation, geometric:
        ``K = K_min^(1−level) · K_max^level`` (0 the softest, 1 the stiffest state in
        which every constraint holds).
    """

    radial_N_per_m: float | None = None
    level: float | None = None

    def __post_init__(self) -> None:
        if (self.radial_N_per_m is None) == (self.level is None):
            raise ValueError("give exactly one of a radial stiffness [N/m] and a level in [0, 1]")
        if self.radial_N_per_m is not None and not (
            math.isfinite(self.radial_N_per_m) and self.radial_N_per_m > 0.0
        ):
            raise ValueError(
                f"radial stiffness must be a finite number > 0 N/m, got {self.radial_N_per_m}"
            )
        if self.level is not None and not (
            math.isfinite(self.level) and 0.0 <= self.level <= 1.0
        ):
            raise ValueError(f"stiffness level must be in [0, 1], got {self.level}")

    def resolve(self, k_min: float, k_max: float) -> float:
        """Radial stiffness [N/m] for a reachable range ``[k_min, k_max]``."""
        if self.radial_N_per_m is not None:
            return self.radial_N_per_m
        assert self.level is not None
        return float(math.exp((1.0 - self.level) * math.log(k_min)
                              + self.level * math.log(k_max)))


def as_stiffness_target(
    stiffness: float | StiffnessTarget | None = None, level: float | None = None
) -> StiffnessTarget:
    """Coerce ``stiffness`` [N/m] or ``level`` into a :class:`StiffnessTarget`."""
    if isinstance(stiffness, StiffnessTarget):
        if level is not None:
            raise ValueError("give a StiffnessTarget or a level, not both")
        return stiffness
    return StiffnessTarget(
        None if stiffness is None else float(stiffness), None if level is None else float(level)
    )
