"""Tendon tensions, lengths and palm orientation predicted by the statics.

The safety check runs every tick, a statics solve costs about 0.3 ms: so the
predictor keeps *linearisation points* (exact equilibria with their sensitivities
``dT/du`` and ``dL/du``) and answers from the nearest one to first order.  When the
commanded rest lengths are further than ``radius_m`` from every point it solves
(warm-started) and adds one.  :meth:`StaticsPredictor.prime` places points along a
planned trajectory before motion, so a run normally solves nothing in the loop.
The first-order error within the radius is second order in the distance; the
benchmark and tests measure it against exact solves.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.kinematics import ActuationMap
from wristctl.statics import EquilibriumResult, WristModel
from wristctl.statics.rotations import (
    matrix_from_rotation_vector,
    quaternion_from_matrix,
    rotate_quaternion_floats,
)

FloatArray = NDArray[np.float64]


class StaticsPredictor:
    """Predict tendon tensions [N], lengths [m] and the palm orientation from motors.

    Parameters
    ----------
    model : WristModel
        The controller's model (with the scene's load, if any).
    actuation : ActuationMap
    radius_m : float
        Largest rest-length distance (∞-norm) answered from a linearisation [m].
    gravity : array_like, shape (3,), optional
        The scene's gravity [m/s²]; the model's default when None.
    """

    def __init__(self, model: WristModel, actuation: ActuationMap, radius_m: float,
                 gravity: ArrayLike | None = None) -> None:
        if not radius_m > 0:
            raise ValueError(f"radius_m must be > 0, got {radius_m}")
        self.model = model
        self.actuation = actuation
        self.radius_m = float(radius_m)
        self.gravity = None if gravity is None else np.asarray(gravity, dtype=float)
        self._neutral, self._matrix = actuation.neutral, actuation.matrix
        n = len(model.tendon_names)
        self._u = np.empty((0, n))
        self._urows: list[FloatArray] = []  # the rows of _u, and _u transposed:
        self._ucols = np.empty((n, 0))  # the search reduces across rows, which is cheap
        self._T: list[FloatArray] = []
        self._L: list[FloatArray] = []
        self._dT: list[FloatArray] = []
        self._dL: list[FloatArray] = []
        self._R: list[FloatArray] = []
        self._dphi: list[FloatArray] = []
        self._r: list[FloatArray] = []
        self._q: list[FloatArray] = []
        self._dr: list[FloatArray] = []
        self._base: list[FloatArray] = []
        self._J: list[FloatArray] = []
        self._qt: list[tuple[float, float, float, float]] = []  # _q as plain floats
        self._last: EquilibriumResult | None = None
        self._hint = 0
        self._n = n
        # check_values' last query and answer: a dwell commands the same motors tick
        # after tick, and the same point answers them with the same values.
        self._check_key: bytes | None = None
        self._check_hint = -1
        self._check_out: tuple | None = None
        self.solves = 0

    @property
    def points(self) -> int:
        """Number of linearisation points held."""
        return len(self._T)

    def _add(self, u: FloatArray) -> int:
        res = self.model.equilibrium(u, gravity=self.gravity, start=self._last)
        self._last = res
        self.solves += 1
        self._u = np.vstack([self._u, u])
        self._urows.append(self._u[-1].copy())
        self._ucols = np.ascontiguousarray(self._u.T)
        self._T.append(res.tendon_tensions.copy())
        self._L.append(res.tendon_lengths.copy())
        self._dT.append(res.tendon_tension_sensitivity)
        self._dL.append(res.tendon_length_sensitivity)
        p = self.model.geometry.palm
        self._R.append(res.rotations[p].copy())
        self._dphi.append(res.state_sensitivity[6 * p + 3 : 6 * p + 6].copy())
        self._r.append(res.positions[p].copy())
        self._q.append(res.quaternion("palm"))
        self._qt.append(tuple(self._q[-1].tolist()))
        self._dr.append(res.state_sensitivity[6 * p : 6 * p + 3].copy())
        # The tick's view of the point: one value vector and one Jacobian, so a
        # prediction is a single matrix-vector product.
        self._base.append(np.concatenate([self._T[-1], self._L[-1], self._r[-1], np.zeros(3)]))
        self._J.append(np.vstack([self._dT[-1], self._dL[-1], self._dr[-1], self._dphi[-1]]))
        return len(self._T) - 1

    def _nearest(self, u: FloatArray) -> int:
        return self._nearest_du(u)[0]

    def _nearest_du(self, u: FloatArray) -> tuple[int, FloatArray]:
        """The point that answers ``u`` (added when none is near) and ``u - u_i``."""
        i = self._hint
        # Motion is continuous: the last point usually still serves.  The ∞-norm on
        # plain floats (numpy's reductions cost more than the values on four tendons).
        if i < len(self._T):
            du = u - self._urows[i]
            if max(map(abs, du.tolist())) <= self.radius_m:
                return i, du
        if len(self._T):
            # The ∞-norm distance to every point, max(|u_i - u|) over the tendons,
            # reduced across the rows of the transposed store: the same values as a
            # reduction along each point's row, at a quarter of the cost.
            d = np.maximum.reduce(np.abs(self._ucols - u[:, None]), axis=0)
            i = int(np.argmin(d))
            if d[i] <= self.radius_m:
                return i, u - self._urows[i]
        i = self._add(u)
        return i, u - self._urows[i]

    def predict_rest(self, rest_lengths: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Tensions [N] and lengths [m] of the tendons for rest lengths ``u`` [m]."""
        u = np.asarray(rest_lengths, dtype=float)
        i = self._nearest(u)
        self._hint = i
        du = u - self._u[i]
        return self._T[i] + self._dT[i] @ du, self._L[i] + self._dL[i] @ du

    def predict(self, motors: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Tensions [N] and lengths [m] of the tendons for joint motor coordinates."""
        return self.predict_rest(self.actuation.rest_lengths_from_motors(motors))

    def palm_pose(self, motors: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Palm position [m] and orientation ``(w, x, y, z)`` for joint motor coordinates.

        First order: ``r ≈ r_i + dr/du Δu`` and ``R ≈ exp([dφ/du · Δu]×) R_i``.
        """
        u = self.actuation.rest_lengths_from_motors(motors)
        i = self._nearest(u)
        self._hint = i
        du = u - self._u[i]
        R = matrix_from_rotation_vector(self._dphi[i] @ du) @ self._R[i]
        return self._r[i] + self._dr[i] @ du, quaternion_from_matrix(R)

    def evaluate(self, motors: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray,
                                                     FloatArray]:
        """Everything for one control tick from one nearest-point lookup.

        Parameters
        ----------
        motors : ndarray, shape (n_motors,)
            Joint motor coordinates (finite; the caller checked them).

        Returns
        -------
        tensions [N], lengths [m], palm position [m], palm quaternion (w, x, y, z)
        """
        y, q = self._tick_values(motors)
        n = self._n
        return (np.array(y[:n]), np.array(y[n:2 * n]), np.array(y[2 * n:2 * n + 3]),
                np.array(q))

    def check_values(self, motors: FloatArray) -> tuple[float, float, float,
                                                        tuple[float, float, float],
                                                        tuple[float, float, float, float]]:
        """What the control tick checks and records, as plain floats (one lookup).

        The same first-order prediction as :meth:`evaluate`, reduced to what the tick
        uses, without building arrays.

        Parameters
        ----------
        motors : ndarray, shape (n_motors,)
            Joint motor coordinates (finite; the caller checked them).

        A query with the motors of the last one (the same bytes), answered from the
        same point (the hint unchanged), returns the last answer without recomputing it: the lookup
        would find that point again and compute the same values.

        Returns
        -------
        t_min, t_max : float
            Smallest and largest predicted tendon tension [N].
        l_min : float
            Smallest predicted tendon length [m].
        position : tuple of float
            Palm position [m], 3 values.
        quaternion : tuple of float
            Palm orientation ``(w, x, y, z)``.
        """
        key = motors.tobytes()  # bit for bit (a zero's sign can show in the values)
        if key == self._check_key and self._hint == self._check_hint:
            return self._check_out  # type: ignore[return-value]
        y, q = self._tick_values(motors)
        n = self._n
        t = y[:n]
        out = (min(t), max(t), min(y[n:2 * n]), tuple(y[2 * n:2 * n + 3]), q)
        self._check_key, self._check_hint, self._check_out = key, self._hint, out
        return out

    def _tick_values(self, motors: FloatArray) -> tuple[list[float],
                                                        tuple[float, float, float, float]]:
        """The stacked prediction ``[T, L, r, φ]`` as a list, and the palm quaternion."""
        # ``.dot``: the same BLAS product as ``@`` at half the call cost.
        u = self._neutral + self._matrix.dot(motors)  # no re-validation in the tick
        i, du = self._nearest_du(u)
        self._hint = i
        y = (self._base[i] + self._J[i].dot(du)).tolist()
        n = self._n
        return y, rotate_quaternion_floats(y[2 * n + 3], y[2 * n + 4], y[2 * n + 5], self._qt[i])

    def palm_quaternion(self, motors: ArrayLike) -> FloatArray:
        """Palm orientation ``(w, x, y, z)`` predicted for joint motor coordinates."""
        return self.palm_pose(motors)[1]

    def prime(self, motor_samples: ArrayLike) -> None:
        """Place linearisation points along a planned path (before motion).

        Parameters
        ----------
        motor_samples : array_like, shape (n, n_motors)
            Motor coordinates along the path, in path order.
        """
        for m in np.asarray(motor_samples, dtype=float):
            u = self.actuation.rest_lengths_from_motors(m)
            self._hint = self._nearest(u)
