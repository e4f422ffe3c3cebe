"""A motor state of the exact inverse: the equilibrium it produces, its tilt and
log stiffness, and the tilt Jacobian (internal to :mod:`wristctl.kinematics`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics.model import EquilibriumResult
from wristctl.statics.rotations import tilt_rotation_jacobian

FloatArray = NDArray[np.float64]


class NoSolution(Exception):
    """Internal: the Newton iteration could not reach the target (reason in the message)."""


@dataclass
class State:
    """One evaluated motor state (internal)."""

    motors: FloatArray
    eq: EquilibriumResult
    tilt: FloatArray
    log_k: float
    _jac: FloatArray | None = field(default=None, repr=False)
    # The tilt Jacobian of the Newton iterate this state was stepped from (1e-5 rad
    # away or less): good enough for the predictor of the next solve from here.
    _jac_near: FloatArray | None = field(default=None, repr=False)

    @property
    def twist(self) -> float:
        """Palm twist about z [rad]."""
        return self.eq.palm_tilt_twist[1]

    def tilt_jacobian(self, actuation: ActuationMap) -> FloatArray:
        """∂(rx, ry)/∂motors, shape (2, n_motors): implicit differentiation of the
        equilibrium (the palm rows of ``−H⁻¹ ∂g/∂u``, sharing the Hessian inverse of
        the radial stiffness), mapped by the rotation-to-tilt rows of
        :func:`~wristctl.statics.rotations.tilt_rotation_jacobian`."""
        if self._jac is None:
            eq = self.eq
            dphi_du = eq.palm_rotation_sensitivity()
            self._jac = tilt_rotation_jacobian(eq.rotations[eq.model.geometry.palm]) @ (
                dphi_du @ actuation.matrix)
        return self._jac
