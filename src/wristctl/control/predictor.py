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
from wristctl.kinematics.nearest import NearestPoints
from wristctl.statics import EquilibriumResult, WristModel
from wristctl.statics.rotations import rotate_quaternion_floats

FloatArray = NDArray[np.float64]
Prediction = tuple[list[float], int]
"""A first-order prediction: ``[T, L, r, φ]`` and the linearisation point it is from."""


class StaticsPredictor:
    """Predict tendon tensions [N], lengths [m] and the palm orientation from motors.

    Each linearisation point keeps one value vector ``y_i = [T, L, r, 0]`` (tensions,
    lengths, palm position, and a zero rotation) and one Jacobian
    ``J_i = ∂[T, L, r, φ]/∂u``, so every prediction is ``y_i + J_i Δu`` (one
    matrix-vector product) and the palm orientation is the point's rotated by ``φ``.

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
        self.lookup = NearestPoints(np.full(n, self.radius_m))
        """The linearisation points (rest lengths [m]) and which one served last."""
        self._values: list[FloatArray] = []  # y_i = [T, L, r, 0]
        self._jacobians: list[FloatArray] = []  # J_i = d[T, L, r, phi]/du
        self._quaternions: list[tuple[float, float, float, float]] = []  # q_i, plain floats
        self._last: EquilibriumResult | None = None
        # The last check_limits question and answer: a held setpoint (a dwell) asks the
        # same motors every tick.  Any other lookup may move the lookup's hint, after
        # which the same question could be answered from another point: it forgets.
        self._last_check: tuple[list[float], tuple[float, float, float, Prediction]] | None \
            = None
        self._n = n
        self.solves = 0

    @property
    def points(self) -> int:
        """Number of linearisation points held."""
        return len(self.lookup)

    def _add(self, u: FloatArray) -> int:
        self._last_check = None
        res = self.model.equilibrium(u, gravity=self.gravity, start=self._last)
        self._last = res
        self.solves += 1
        p = self.model.geometry.palm
        ds = res.state_sensitivity
        self._values.append(np.concatenate([res.tendon_tensions, res.tendon_lengths,
                                            res.positions[p], np.zeros(3)]))
        self._jacobians.append(np.vstack([res.tendon_tension_sensitivity,
                                          res.tendon_length_sensitivity,
                                          ds[6 * p:6 * p + 3], ds[6 * p + 3:6 * p + 6]]))
        self._quaternions.append(tuple(res.quaternion("palm").tolist()))
        return self.lookup.add(u)

    def _linear(self, u: FloatArray) -> tuple[list[float], int]:
        """``[T, L, r, φ]`` at rest lengths ``u`` as a list, and the point it is taken
        from; solves and adds a point when none lies within the radius."""
        self._last_check = None
        i = self.lookup.find(u)
        if i < 0:
            i = self._add(u)
        # ``.dot``: the same BLAS product as ``@`` at half the call cost.
        return (self._values[i] + self._jacobians[i].dot(u - self.lookup.point(i))).tolist(), i

    def _quaternion(self, y: list[float], i: int) -> tuple[float, float, float, float]:
        """The palm quaternion of the prediction ``y`` from point ``i``."""
        n = self._n
        return rotate_quaternion_floats(y[2 * n + 3], y[2 * n + 4], y[2 * n + 5],
                                        self._quaternions[i])

    def _prediction(self, u: FloatArray) -> tuple[list[float],
                                                  tuple[float, float, float, float]]:
        """``[T, L, r, φ]`` at rest lengths ``u`` as a list, and the palm quaternion."""
        y, i = self._linear(u)
        return y, self._quaternion(y, i)

    def predict_rest(self, rest_lengths: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Tensions [N] and lengths [m] of the tendons for rest lengths ``u`` [m]."""
        y, _ = self._prediction(np.asarray(rest_lengths, dtype=float))
        n = self._n
        return np.array(y[:n]), np.array(y[n:2 * n])

    def predict(self, motors: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Tensions [N] and lengths [m] of the tendons for joint motor coordinates."""
        return self.predict_rest(self.actuation.rest_lengths_from_motors(motors))

    def palm_pose(self, motors: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Palm position [m] and orientation ``(w, x, y, z)`` for joint motor coordinates.

        First order: ``r ≈ r_i + dr/du Δu`` and ``q ≈ exp(dφ/du · Δu) q_i``.
        """
        y, q = self._prediction(self.actuation.rest_lengths_from_motors(motors))
        n = self._n
        return np.array(y[2 * n:2 * n + 3]), np.array(q)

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
        y, q = self._prediction(self._neutral + self._matrix.dot(motors))
        n = self._n
        return (np.array(y[:n]), np.array(y[n:2 * n]), np.array(y[2 * n:2 * n + 3]),
                np.array(q))

    def check_values(self, motors: FloatArray) -> tuple[float, float, float,
                                                        tuple[float, float, float],
                                                        tuple[float, float, float, float]]:
        """:meth:`check_limits` and its :meth:`palm_of` in one call, as plain floats:
        ``(t_min, t_max, l_min, position, quaternion)`` in N, N, m, m and (w, x, y, z),
        for joint motor coordinates ``motors`` (finite; the caller checked them)."""
        t_min, t_max, l_min, prediction = self.check_limits(motors)
        return (t_min, t_max, l_min, *self.palm_of(prediction))

    def check_limits(self, motors: FloatArray) -> tuple[float, float, float, Prediction]:
        """What the safety check compares with its limits (one lookup), and the
        prediction they come from: its palm pose (:meth:`palm_of`) is computed only
        when a caller needs it (a recording, a tracking error).  The same motors as
        the last question get the last answer (a held setpoint asks every tick) unless
        another lookup came between.

        Parameters
        ----------
        motors : ndarray, shape (n_motors,)
            Joint motor coordinates (finite; the caller checked them).

        Returns
        -------
        t_min, t_max : float
            Smallest and largest predicted tendon tension [N].
        l_min : float
            Smallest predicted tendon length [m].
        prediction : Prediction
            For :meth:`palm_of` (opaque).
        """
        key = motors.tolist()
        last = self._last_check
        if last is not None and last[0] == key:
            return last[1]  # (== is False for NaN: a NaN question is always asked)
        # No re-validation of the map's input in the tick: the caller checked it.
        prediction = self._linear(self._neutral + self._matrix.dot(motors))
        y, n = prediction[0], self._n
        t = y[:n]
        answer = min(t), max(t), min(y[n:2 * n]), prediction
        self._last_check = key, answer
        return answer

    def palm_of(self, prediction: Prediction) -> tuple[tuple[float, float, float],
                                                      tuple[float, float, float, float]]:
        """The palm position [m] and orientation ``(w, x, y, z)`` of a prediction of
        :meth:`check_limits`, as plain floats."""
        y, i = prediction
        n = self._n
        return (y[2 * n], y[2 * n + 1], y[2 * n + 2]), self._quaternion(y, i)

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
        self._last_check = None
        for m in np.asarray(motor_samples, dtype=float):
            u = self.actuation.rest_lengths_from_motors(m)
            if self.lookup.find(u) < 0:
                self._add(u)
