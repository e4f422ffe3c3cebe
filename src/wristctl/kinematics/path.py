"""Inverse kinematics along a planned path: exact at samples, first order between.

A task-space scene knows its whole path before it moves (Ruckig plans it offline).
:class:`PathInverse` solves the ``exact`` inverse at points along that path (warm
started, in path order, so each costs a few milliseconds) and keeps the local
Jacobian ``∂(rx, ry, K)/∂motors`` from implicit differentiation (tilt rows) and a
central difference (stiffness row).  In the control loop a query is answered from
the nearest point to first order — microseconds, no table to build — and a query
further than the radius from every point is solved exactly and added.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.kinematics.forward import tilt_motor_jacobian
from wristctl.kinematics.inverse import InverseKinematics
from wristctl.kinematics.nearest import NearestPoints

FloatArray = NDArray[np.float64]


class PathInverse:
    """``(rx [rad], ry [rad], K [N/m]) → (θ1 [rad], θ2 [rad], d3 [m])`` near a path.

    Parameters
    ----------
    ik : InverseKinematics
        Supplies the exact solves and the constraint checks.
    tilt_radius_rad : float
        Largest tilt distance answered from a point.
    stiffness_radius : float
        Largest relative stiffness distance answered from a point.  Where the loop
        changes points the setpoint jumps by the first-order answer's error there,
        second order in the radius: at 5 % a stiffness move jumped M3 by 36 µm, more
        than a tick at the screw's velocity limit allows; 2 % keeps it a quarter of that
        (and costs a point or two per scene).
    fd_step_m : float
        Screw step for the stiffness derivative [m] (the capstans use the same
        tendon travel).
    """

    def __init__(self, ik: InverseKinematics, *, tilt_radius_rad: float = 0.02,
                 stiffness_radius: float = 0.02, fd_step_m: float = 2e-6) -> None:
        self.ik = ik
        self.tilt_radius_rad = float(tilt_radius_rad)
        self.stiffness_radius = float(stiffness_radius)
        self.fd_step_m = float(fd_step_m)
        self.lookup = NearestPoints([tilt_radius_rad, tilt_radius_rad, stiffness_radius],
                                    relative=[False, False, True])
        """The solved task points ``(rx, ry, K)`` and which one served last."""
        self._m: list[FloatArray] = []
        self._Jinv: list[FloatArray] = []
        self.solves = 0

    @property
    def points(self) -> int:
        """Number of exact solutions held."""
        return len(self._m)

    def add(self, x: ArrayLike) -> int:
        """Solve the exact inverse at task point ``x`` and keep it (returns its index).

        Raises
        ------
        UnreachableTarget
            The point violates a constraint (named, with the nearest reachable value).
        """
        x = np.asarray(x, dtype=float)
        res = self.ik.solve(x[:2], float(x[2]), method="exact")
        self.solves += 1
        eq, m = res.equilibrium, res.motors
        amap = self.ik.actuation
        J = np.empty((3, 3))
        J[:2] = tilt_motor_jacobian(eq, amap)[:2]
        # dK/dm by central differences of warm solves; each motor moves its tendons
        # by fd_step_m (capstans: r·θ, screw: pulley ratio · d).
        steps = self.fd_step_m / np.max(np.abs(amap.matrix), axis=0)
        for j in range(3):
            dm = np.zeros(3)
            dm[j] = steps[j]
            kp = self.ik.model.equilibrium(amap.rest_lengths_from_motors(m + dm),
                                           gravity=self.ik.gravity, start=eq).radial_stiffness
            km = self.ik.model.equilibrium(amap.rest_lengths_from_motors(m - dm),
                                           gravity=self.ik.gravity, start=eq).radial_stiffness
            J[2, j] = (kp - km) / (2.0 * steps[j])
        self._m.append(m.copy())
        self._Jinv.append(np.linalg.inv(J))
        return self.lookup.add(x)

    def motors(self, x: ArrayLike) -> FloatArray:
        """Motor coordinates for task point ``x`` (first order from the nearest point;
        a point further than the radii from every one is solved and added)."""
        x = np.asarray(x, dtype=float)
        i = self.lookup.find(x)
        if i < 0:
            i = self.add(x)
        return self._m[i] + self._Jinv[i].dot(x - self.lookup.point(i))  # `@`'s product

    def prime(self, samples: ArrayLike) -> None:
        """Solve along a path given as task points in path order (before motion)."""
        for x in np.asarray(samples, dtype=float):
            self.motors(x)
