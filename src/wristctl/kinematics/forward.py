"""Forward kinematics: motor positions → rest lengths → statics → palm pose and stiffness.

Motor positions are joint-side coordinates ``(θ1 [rad], θ2 [rad], d3 [m])`` in the
order of :attr:`ActuationMap.motor_names` (README *Conventions* for the signs).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics.model import EquilibriumResult, WristModel
from wristctl.statics.rotations import quaternion_multiply, swing_twist

FloatArray = NDArray[np.float64]

_FD_STEP_RAD = 1e-7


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


def tilt_from_rotation_jacobian(quaternion: ArrayLike) -> FloatArray:
    """∂(rx, ry, twist)/∂φ for a world-frame rotation increment φ of the palm.

    The palm's rotation moves as ``R ← exp([δφ]×) R`` (world-frame increments, the
    convention of :attr:`EquilibriumResult.state_sensitivity`).  Central differences of
    :func:`~wristctl.statics.rotations.swing_twist`, exact to ~1e-9.

    Returns
    -------
    ndarray, shape (3, 3)
        Rows ``rx, ry`` [rad/rad] and twist [rad/rad]; columns ``φx, φy, φz``.
    """
    q = np.asarray(quaternion, dtype=float)
    h = _FD_STEP_RAD
    J = np.empty((3, 3))
    for k in range(3):
        dq = np.zeros(4)
        dq[0] = np.cos(h / 2.0)
        dq[1 + k] = np.sin(h / 2.0)
        tp, wp = swing_twist(quaternion_multiply(dq, q))
        dq[1 + k] = -dq[1 + k]
        tm, wm = swing_twist(quaternion_multiply(dq, q))
        J[:2, k] = (tp - tm) / (2.0 * h)
        J[2, k] = (wp - wm) / (2.0 * h)
    return J


def tilt_of_rotation(R: FloatArray) -> tuple[float, float]:
    """The tilt ``(rx, ry)`` [rad] of a rotation matrix, in closed form.

    The swing of :func:`~wristctl.statics.rotations.swing_twist` is the shortest
    rotation taking the z axis to ``b = R e_z`` (the twist leaves ``e_z`` alone), so its
    rotation vector is ``θ (e_z × b)/|e_z × b|`` with ``θ = atan2(|e_z × b|, b_z)``.  Plain
    float arithmetic on the third column only: the inverse kinematics evaluates this
    for every statics solve.

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        Body-to-world rotation.

    Returns
    -------
    rx, ry : float
        [rad]; ``(0, 0)`` when the z axis is not tilted.
    """
    bx, by, bz = float(R[0, 2]), float(R[1, 2]), float(R[2, 2])
    s = math.hypot(bx, by)
    if s < 1e-15:
        return 0.0, 0.0
    g = math.atan2(s, bz) / s
    return -by * g, bx * g


def tilt_rotation_jacobian(R: FloatArray) -> FloatArray:
    """∂(rx, ry)/∂φ of :func:`tilt_of_rotation` for a world-frame rotation increment φ.

    ``R ← exp([δφ]×) R`` moves ``b = R e_z`` by ``δb = δφ × b``; the derivative of the
    closed form through it (the same derivative as the central differences of
    :func:`tilt_from_rotation_jacobian`, without their rounding).

    Parameters
    ----------
    R : ndarray, shape (3, 3)
        Body-to-world rotation of the palm.

    Returns
    -------
    ndarray, shape (2, 3)
        [rad/rad]; columns ``φx, φy, φz``.
    """
    bx, by, bz = float(R[0, 2]), float(R[1, 2]), float(R[2, 2])
    s2 = bx * bx + by * by
    s = math.sqrt(s2)
    r2 = s2 + bz * bz
    if s < 1e-8:  # θ/s → 1/b_z; the ∂g/∂s term is O(s²) here
        g, gs_over_s = 1.0 / bz, 0.0
    else:
        theta = math.atan2(s, bz)
        g = theta / s
        gs_over_s = (bz / r2 - g) / s2  # (∂g/∂s)/s, g = θ/s
    gz = -1.0 / r2  # ∂g/∂b_z
    # d(rx, ry) = (−b_y, b_x) dg + g (−db_y, db_x), dg = gs_over_s (b_x db_x + b_y db_y) + gz db_z
    # ∂T/∂b, rows rx, ry:
    t00, t01, t02 = -by * gs_over_s * bx, -by * gs_over_s * by - g, -by * gz
    t10, t11, t12 = bx * gs_over_s * bx + g, bx * gs_over_s * by, bx * gz
    # ∂b/∂φ = −[b]× = [[0, b_z, −b_y], [−b_z, 0, b_x], [b_y, −b_x, 0]]
    return np.array([
        [-t01 * bz + t02 * by, t00 * bz - t02 * bx, -t00 * by + t01 * bx],
        [-t11 * bz + t12 * by, t10 * bz - t12 * bx, -t10 * by + t11 * bx],
    ])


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
