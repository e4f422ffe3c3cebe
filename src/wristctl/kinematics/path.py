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
        Largest relative stiffness distance answered from a point.
    fd_step_m : float
        Screw step for the stiffness derivative [m] (the capstans use the same
        tendon travel).
    """

    def __init__(self, ik: InverseKinematics, *, tilt_radius_rad: float = 0.02,
                 stiffness_radius: float = 0.05, fd_step_m: float = 2e-6) -> None:
        self.ik = ik
        self.tilt_radius_rad = float(tilt_radius_rad)
        self.stiffness_radius = float(stiffness_radius)
        self.fd_step_m = float(fd_step_m)
        self._x = np.empty((0, 3))
        self._xcols = np.empty((3, 0))  # _x transposed, for _distances
        self._xrows: list[FloatArray] = []  # the rows of _x, as arrays and as floats
        self._xl: list[list[float]] = []
        self._last_x: list[float] | None = None  # the last query and its answer
        self._last_m = np.full(3, np.nan)
        self._m: list[FloatArray] = []
        self._Jinv: list[FloatArray] = []
        self._scale = np.array([1.0 / tilt_radius_rad, 1.0 / tilt_radius_rad, 0.0])
        self._hint = 0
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
        self._x = np.vstack([self._x, x])
        self._xcols = np.ascontiguousarray(self._x.T)
        self._xrows.append(x.copy())
        self._xl.append(x.tolist())
        self._last_x = None  # a new point may serve the last query better
        self._m.append(m.copy())
        self._Jinv.append(np.linalg.inv(J))
        return len(self._m) - 1

    def _distance(self, i: int | slice, x: FloatArray) -> FloatArray:
        d = np.abs(self._x[i] - x)
        tilt = d[..., :2] / self.tilt_radius_rad
        k = d[..., 2] / (x[2] * self.stiffness_radius)
        return np.maximum(np.max(tilt, axis=-1), k)

    def _distances(self, x: FloatArray) -> FloatArray:
        """``_distance(slice(None), x)``: the same operations on the transposed store,
        reduced across its rows (elementwise maxima) instead of along each point's."""
        d = np.abs(self._xcols - x[:, None])
        r = self.tilt_radius_rad
        return np.maximum(np.maximum(d[0] / r, d[1] / r), d[2] / (x[2] * self.stiffness_radius))

    def motors(self, x: ArrayLike) -> FloatArray:
        """Motor coordinates for task point ``x`` (first order from the nearest point).

        A query at the same point as the last one (a dwell holds its target) returns
        the last answer without recomputing it; the nearest-point test runs on plain
        floats (numpy's per-call cost exceeds the arithmetic on three values).
        """
        x = np.asarray(x, dtype=float)
        xl = x.tolist()
        if xl == self._last_x:
            return self._last_m.copy()
        i = self._hint
        if not (i < len(self._m) and self._within(i, xl)):
            if len(self._m):
                d = self._distances(x)
                i = int(np.argmin(d))
                if d[i] > 1.0:
                    i = self.add(x)
            else:
                i = self.add(x)
        self._hint = i
        m = self._m[i] + self._Jinv[i].dot(x - self._xrows[i])  # `@`'s product, cheaper
        self._last_x, self._last_m = xl, m
        return m.copy()

    def _within(self, i: int, x: list[float]) -> bool:
        """``_distance(i, x) <= 1`` on plain floats (the same operations; False for NaN)."""
        xi = self._xl[i]
        r = self.tilt_radius_rad
        return (abs(xi[0] - x[0]) / r <= 1.0 and abs(xi[1] - x[1]) / r <= 1.0
                and abs(xi[2] - x[2]) / (x[2] * self.stiffness_radius) <= 1.0)

    def prime(self, samples: ArrayLike) -> None:
        """Solve along a path given as task points in path order (before motion)."""
        for x in np.asarray(samples, dtype=float):
            self.motors(x)
