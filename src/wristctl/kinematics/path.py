"""Inverse kinematics along a planned path: exact at samples, first order between.

A task-space scene knows its whole path before it moves (Ruckig plans it offline).
:class:`PathInverse` solves the ``exact`` inverse at points along that path (warm
started, in path order, so each costs a few milliseconds) and keeps the local
Jacobian ``∂(rx, ry, K)/∂motors`` from implicit differentiation (tilt rows) and a
forward difference (stiffness row).  In the control loop a query is answered from
the nearest point to first order — microseconds, no table to build — and a query
further than the radius from every point is solved exactly and added.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.disk_cache import cached_json, quantized, solver_source_digest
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
        # Per point, as plain floats: its motors and the rows of its inverse Jacobian.
        self._m: list[list[float]] = []
        self._Jinv: list[list[list[float]]] = []
        # The last question and its answer: a held target (a dwell) asks the same point
        # every tick.  Adding a point forgets it (the new point may serve the question).
        self._last: tuple[list[float], list[float]] | None = None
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
        self._last = None
        res = self.ik.solve(x[:2], float(x[2]), method="exact")
        self.solves += 1
        eq, m = res.equilibrium, res.motors
        amap = self.ik.actuation
        J = np.empty((3, 3))
        J[:2] = tilt_motor_jacobian(eq, amap)[:2]
        # dK/dm by forward differences of warm solves; each motor moves its tendons
        # by fd_step_m (capstans: r·θ, screw: pulley ratio · d).  Forward, not
        # central: their difference, h·K''/2, is 7e-5 of the derivative at the 2 µm
        # step, so the stiffness a point answers over a 2 % move is off by 1.4e-6 of
        # itself (measured along the workspace), far below the first-order answer's own
        # second-order error, and a point costs three solves instead of six.
        steps = self.fd_step_m / np.max(np.abs(amap.matrix), axis=0)
        k0 = eq.radial_stiffness
        for j in range(3):
            dm = np.zeros(3)
            dm[j] = steps[j]
            kp = self.ik.model.equilibrium(amap.rest_lengths_from_motors(m + dm),
                                           gravity=self.ik.gravity, start=eq).radial_stiffness
            J[2, j] = (kp - k0) / steps[j]
        self._m.append(m.tolist())
        self._Jinv.append(np.linalg.inv(J).tolist())
        return self.lookup.add(x)

    def motors(self, x: ArrayLike) -> FloatArray:
        """Motor coordinates for task point ``x`` (first order from the nearest point;
        a point further than the radii from every one is solved and added; the same
        point as the last question gets a copy of the last answer).

        Raises
        ------
        ValueError
            ``x`` is not one point ``(rx [rad], ry [rad], K [N/m])``.
        UnreachableTarget
            A point to add violates a constraint (see :meth:`add`).
        """
        x = np.asarray(x, dtype=float)
        if x.shape != (3,):
            raise ValueError(f"a task point (rx, ry, K) has shape (3,), got {x.shape}")
        key = x.tolist()
        last = self._last
        if last is not None and last[0] == key:  # (never for NaN: NaN == NaN is False)
            return np.array(last[1])
        i = self.lookup.find(x, key)
        if i < 0:
            i = self.add(x)
        # m_i + J_i⁻¹ (x - x_i) on plain floats, each row summed left to right: on three
        # values numpy's per-call cost exceeds the arithmetic, and the result's bits are
        # the same on every CPU (a BLAS product's order of operations is its own).
        p0, p1, p2 = self.lookup.point_floats(i)
        d0, d1, d2 = key[0] - p0, key[1] - p1, key[2] - p2
        m = [mj + (r0 * d0 + r1 * d1 + r2 * d2)
             for mj, (r0, r1, r2) in zip(self._m[i], self._Jinv[i])]  # noqa: B905 (3 and 3)
        self._last = key, m
        return np.array(m)

    def prime(self, samples: ArrayLike, *, cache_dir: Path | None = None) -> bool:
        """Solve along a path given as task points in path order (before motion).

        With ``cache_dir``, a path inverse that holds no point yet keeps what priming
        made (each point, its motors and inverse Jacobian) in ``path-<key>.json``
        there, and the next run of the same path reads it back instead of solving
        again (a scene's path is a hundred exact solves with their derivatives, tenths
        of a second).  The key hashes the configuration content, gravity, the
        limits, the radii and the step, the samples (as whole multiples of 1e-12 rad
        and 1e-9 N/m, so another CPU's last bits give the same key) and the source
        of the statics and kinematics (:mod:`wristctl.disk_cache`).  A point read
        back is the one that was solved: the loop's answers are the same either way.

        Returns
        -------
        bool
            True when the points were read from ``cache_dir``.

        Raises
        ------
        UnreachableTarget
            A sample violates a constraint (nothing is cached).
        """
        xs = np.asarray(samples, dtype=float)
        if xs.ndim != 2 or xs.shape[1] != 3:
            raise ValueError(f"samples must have shape (n, 3), got {xs.shape}")

        def solve_all() -> dict[str, list]:
            for x in xs:
                self.motors(x)
            return self._held()

        if cache_dir is None or self.points:
            solve_all()
            return False
        doc = {"config": self.ik.model.config.raw,
               "gravity_nm_s2": quantized(self.ik.gravity, 1e-9),
               "limits": self.ik.limits.to_json(),
               "radii": [self.tilt_radius_rad, self.stiffness_radius],
               "fd_step_m": self.fd_step_m,
               "tilt_prad": quantized(xs[:, :2].ravel(), 1e-12),
               "stiffness_nN_per_m": quantized(xs[:, 2], 1e-9),
               "version": PATH_CACHE_VERSION, "source": solver_source_digest()}
        held, from_disk = cached_json(cache_dir, "path", doc, solve_all, _same,
                                      _checked_held, "the primed path")
        if from_disk:
            self._last = None
            for x, m, jinv in zip(held["points"], held["motors"], held["jinv"], strict=True):
                self._m.append(m.tolist())
                self._Jinv.append(jinv.tolist())
                self.lookup.add(x)
        return from_disk

    def _held(self) -> dict[str, list]:
        """The points held, their motors and inverse Jacobians, as JSON lists."""
        return {"points": [self.lookup.point(i).tolist() for i in range(self.points)],
                "motors": [list(m) for m in self._m],
                "jinv": [[list(row) for row in j] for j in self._Jinv]}


#: Bumped when what :meth:`PathInverse.prime` keeps on disk changes meaning.
PATH_CACHE_VERSION = 1


def _same(held: dict[str, list]) -> dict[str, list]:
    return held


def _checked_held(value: dict[str, list]) -> dict[str, list]:
    """A cache entry's points, or ValueError when it is not one."""
    arrays = {k: np.array(value[k], dtype=float) for k in ("points", "motors", "jinv")}
    n = len(arrays["points"])
    shapes = tuple(a.shape for a in arrays.values())
    if n == 0 or shapes != ((n, 3), (n, 3), (n, 3, 3)):
        raise ValueError(f"not a primed path: shapes {shapes}")
    if not all(np.all(np.isfinite(a)) for a in arrays.values()):
        raise ValueError("not a primed path: a value is not finite")
    return {k: list(a) for k, a in arrays.items()}
