"""Forward kinematics: motor positions → rest lengths → statics → palm pose and stiffness.

Motor positions are joint-side coordinates ``(θ1 [rad], θ2 [rad], d3 [m])`` in the
order of :attr:`ActuationMap.motor_names` (README *Conventions* for the signs).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics.model import EquilibriumResult, WristModel
from wristctl.statics.rotations import tilt_from_rotation_jacobian

FloatArray = NDArray[np.float64]



def forward(
    model: WristModel,
    motors: ArrayLike,
    *,
    actuation: ActuationMap | None = None,
    start: EquilibriumResult | None = None,
    gravity: ArrayLike | None = None,
    wrench: ArrayLike | None = None,
) -> EquilibriumResult:
    """Equilibrium of the wrist at joint-side motor positions.

    Parameters
    ----------
    model : WristModel
    motors : array_like, shape (n_motors,)
        ``(θ1 [rad], θ2 [rad], d3 [m])`` for the default mechanism.
    actuation : ActuationMap, optional
        Built from ``model.config`` when None.
    start : EquilibriumResult, optional
        Warm start for the statics (the assembly pose when None).
    gravity, wrench : array_like, optional
        As :meth:`WristModel.equilibrium`.

    Returns
    -------
    EquilibriumResult
        Palm pose (``palm_quaternion``, ``palm_tilt_twist``), stiffness
        (``radial_stiffness`` [N/m]), tendon tensions and lengths.

    Raises
    ------
    ValueError
        Wrong shape, non-finite, or motor positions that make a rest length ≤ 0.
    EquilibriumError
        The statics did not converge.
    """
    amap = ActuationMap.from_config(model.config) if actuation is None else actuation
    rest = amap.rest_lengths_from_motors(motors)
    return model.equilibrium(rest, gravity=gravity, wrench=wrench, start=start)


def tilt_motor_jacobian(eq: EquilibriumResult, actuation: ActuationMap) -> FloatArray:
    """∂(rx, ry, twist)/∂motors at an equilibrium, by implicit differentiation.

    ``dx/du = −H⁻¹ ∂g/∂u`` (:attr:`EquilibriumResult.state_sensitivity`), palm
    rotation rows, mapped to tilt coordinates and chained with ``∂u/∂m``
    (:attr:`ActuationMap.matrix`).

    Returns
    -------
    ndarray, shape (3, n_motors)
        [rad/rad] for capstans, [rad/m] for the screw.
    """
    p = eq.model.geometry.palm
    dphi_du = eq.state_sensitivity[6 * p + 3: 6 * p + 6]
    return tilt_from_rotation_jacobian(eq.palm_quaternion) @ dphi_du @ actuation.matrix
