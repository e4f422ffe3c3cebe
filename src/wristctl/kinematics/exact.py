"""The ``exact`` inverse: Newton in motor space on the forward statics.

Three equations ``(rx, ry, log K)`` in three unknowns ``(θ1, θ2, d3)``.  The tilt rows
of the Jacobian come from implicit differentiation of the equilibrium
(:func:`~wristctl.kinematics.forward.tilt_motor_jacobian`); the stiffness row starts
from a finite difference and is kept current by Broyden (rank-one secant) updates, so
an iteration costs one warm statics solve.  Far targets are reached by continuation:
the statics is warm-started along the path from the previous equilibrium, and a
step whose solve fails is halved.

Everything here works in tilt coordinates ``(rx, ry)`` [rad] and natural-log
stiffness; :mod:`wristctl.kinematics.inverse` is the public face.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.errors import EquilibriumError
from wristctl.kinematics.actuation import ActuationMap, MotorKind
from wristctl.kinematics.constraints import (
    Constraint,
    ConstraintName,
    Limits,
    Margins,
    margins,
    motor_range,
)
from wristctl.kinematics.state import NoSolution, State
from wristctl.kinematics.stiffness_range import RangeSearch, RangeSearching, StiffnessRange
from wristctl.statics.model import EquilibriumResult, WristModel
from wristctl.statics.rotations import tilt_of_rotation

FloatArray = NDArray[np.float64]

__all__ = ["ExactSolver", "NoSolution", "RangeSearch", "State", "StiffnessRange"]

TILT_TOLERANCE_RAD = 1e-9
"""Newton stops when the tilt residual is below this [rad] (the contract is 1e-6)."""
LOG_STIFFNESS_TOLERANCE = 1e-9
"""…and the relative stiffness residual below this."""

_MAX_ITERATIONS = 40
_MAX_HALVINGS = 10
_MAX_CAPSTAN_STEP_RAD = 0.35
_MAX_SCREW_STEP_M = 0.002


class ExactSolver(RangeSearching):
    """Newton on the forward statics (one instance per model; keeps its warm start).

    Parameters
    ----------
    model : WristModel
    actuation : ActuationMap
    limits : Limits
    gravity : array_like, shape (3,), optional
        [m/s²]; the configuration's when None.
    """

    def __init__(self, model: WristModel, actuation: ActuationMap, limits: Limits,
                 gravity: ArrayLike | None = None) -> None:
        self.model = model
        self.actuation = actuation
        self.limits = limits
        self.gravity = None if gravity is None else np.asarray(gravity, dtype=float)
        n = actuation.n_motors
        # Tendon-length equivalent of each motor unit: makes the secant update unit-free.
        self._scale = np.abs(actuation.matrix).max(axis=0)
        self._motor_scale = np.where(
            np.array([k == MotorKind.CAPSTAN for k in actuation.motor_kinds]), 0.1, 1e-3
        )
        self._max_step = np.array(
            [_MAX_CAPSTAN_STEP_RAD if k == MotorKind.CAPSTAN else _MAX_SCREW_STEP_M
             for k in actuation.motor_kinds]
        )
        self._screw = [i for i, k in enumerate(actuation.motor_kinds) if k == MotorKind.SCREW]
        if len(self._screw) != 1 or n - 1 != 2:
            raise ValueError(
                "the inverse kinematics expects two capstan motors and one screw motor, got "
                f"{list(zip(actuation.motor_names, actuation.motor_kinds, strict=True))}"
            )
        self._palm = model.geometry.palm
        self._motor_shape = (n,)
        self._max_step_list = self._max_step.tolist()
        # The model's own default array when the values are the same: the statics
        # then skips checking the gravity vector on every solve (same numbers).
        self._gravity_arg = (None if self.gravity is None
                             or np.array_equal(self.gravity, model.default_gravity)
                             else self.gravity)
        self._caps = [i for i in range(n) if i != self._screw[0]]
        self._neutral_rest = actuation.neutral
        self._matrix = actuation.matrix
        self._neutral: State | None = None
        self._last: State | None = None
        self._k_row: FloatArray | None = None
        self._profile: tuple[FloatArray, FloatArray] | None = None
        self._d3_window: tuple[float, float] | None = None

    # -- evaluation ----------------------------------------------------------
    def evaluate(self, motors: ArrayLike, start: EquilibriumResult | None) -> State:
        """Solve the statics at ``motors``; raises NoSolution when it cannot."""
        m = np.asarray(motors, dtype=float).copy()
        # ActuationMap.rest_lengths_from_motors' arithmetic, with its checks on plain
        # floats (numpy's isfinite/all on three numbers cost more than the product).
        if m.shape != self._motor_shape or not all(map(math.isfinite, m.tolist())):
            self.actuation.rest_lengths_from_motors(m)  # raises its ValueError
        rest = self._neutral_rest + self._matrix @ m
        if min(rest.tolist()) <= 0.0:
            raise NoSolution(f"rest lengths {np.round(rest * 1e3, 3).tolist()} mm are not > 0")
        try:
            eq = self.model.equilibrium(rest, gravity=self._gravity_arg, start=start)
        except EquilibriumError as exc:
            raise NoSolution(str(exc)) from exc
        k = eq.radial_stiffness
        if not (k > 0.0 and math.isfinite(k)):
            raise NoSolution(f"radial stiffness {k:.4g} N/m is not positive (slack or unstable)")
        return self._state(m, eq, math.log(k))

    def _state(self, motors: FloatArray, eq: EquilibriumResult, log_k: float) -> State:
        """The :class:`State` of a solved equilibrium (tilt in closed form,
        :func:`~wristctl.statics.rotations.tilt_of_rotation`)."""
        rx, ry = tilt_of_rotation(eq.rotations[self._palm])
        return State(motors, eq, np.array([rx, ry]), log_k)

    def margins(self, state: State) -> Margins:
        """Constraint margins of a state."""
        return margins(state.eq, state.motors, self.limits)

    def score(self, state: State) -> float:
        """Smallest scaled constraint margin (≥ 0 when every constraint holds)."""
        return self.margins(state).scaled_min(self._motor_scale)

    def binding(self, state: State) -> ConstraintName:
        """The constraint with the smallest scaled margin."""
        mg = self.margins(state)
        if not mg.stable:
            return Constraint.STABILITY
        parts: dict[ConstraintName, float] = {
            Constraint.REMAINING_LENGTH: mg.remaining_length_m / 1e-3,
            Constraint.TENSION_MIN: mg.tension_min_N,
            Constraint.TENSION_MAX: mg.tension_max_N,
            Constraint.CONTACT: min(mg.contact_gap_m / 1e-3, 1e9),
        }
        for name, g, s in zip(self.limits.motor_names, mg.motor, self._motor_scale, strict=True):
            parts[motor_range(name)] = g / s
        return min(parts, key=lambda key: parts[key])

    @contextlib.contextmanager
    def kept_warm_start(self) -> Iterator[None]:
        """A block whose solves leave the warm start as it was.

        :meth:`solve` starts from the last solution (and its Broyden row), and the
        stiffness-range search marches from it: a caller that solves on the side (the
        limit search's margin along a ray) restores both when the block ends.
        """
        saved = self._last, self._k_row
        try:
            yield
        finally:
            self._last, self._k_row = saved

    def forget_warm_start(self) -> None:
        """Solve and search from neutral from now on, as a new solver does (the
        neutral state, the zero-tilt stiffness profile and the screw window, which
        depend only on the model, are kept)."""
        self._last, self._k_row = None, None

    @property
    def neutral(self) -> State:
        """The state at zero motor coordinates."""
        if self._neutral is None:
            self._neutral = self.evaluate(self.actuation.zero.copy(), self.model.neutral)
        return self._neutral

    def reach(self, motors: FloatArray, start: State, depth: int = 0) -> State:
        """Evaluate ``motors`` from ``start`` by continuation.

        The segment is walked in steps no longer than the Newton step limits
        (``_MAX_CAPSTAN_STEP_RAD`` = 0.35 rad per capstan, ``_MAX_SCREW_STEP_M`` = 2 mm of
        screw travel), each statics solve warm-started from the
        previous one, so the equilibrium follows the mechanism's own branch instead of
        jumping to another one; a step that fails is halved (up to 6 times).
        """
        motors = np.asarray(motors, dtype=float)
        if depth == 0:
            # np.max(np.abs(Δ) / step)'s arithmetic on plain floats (three motors).
            n = math.ceil(max(abs(a - b) / s for a, b, s in zip(
                motors.tolist(), start.motors.tolist(), self._max_step_list, strict=True)))
            if n > 1:
                st = start
                for i in range(1, n + 1):
                    st = self.reach(start.motors + (motors - start.motors) * (i / n), st, 1)
                return st
        try:
            return self.evaluate(motors, start.eq)
        except NoSolution:
            if depth >= 6:
                raise
        mid = self.reach(0.5 * (start.motors + motors), start, depth + 1)
        return self.reach(motors, mid, depth + 1)

    # -- Newton --------------------------------------------------------------
    def _initial_k_row(self, state: State) -> FloatArray:
        """∂log K/∂motors by forward differences (3 warm solves)."""
        row = np.empty(self.actuation.n_motors)
        for j in range(self.actuation.n_motors):
            h = 1e-4 if self.actuation.motor_kinds[j] == MotorKind.CAPSTAN else 1e-5
            m = state.motors.copy()
            m[j] += h
            try:
                row[j] = (self.evaluate(m, state.eq).log_k - state.log_k) / h
            except NoSolution:
                m[j] -= 2 * h
                row[j] = (state.log_k - self.evaluate(m, state.eq).log_k) / h
        return row

    def solve(self, tilt: ArrayLike, log_k: float, *, start: State | None = None,
              guess: ArrayLike | None = None, max_iterations: int = _MAX_ITERATIONS
              ) -> State:
        """Motor state whose tilt is ``tilt`` [rad] and radial stiffness ``exp(log_k)`` [N/m].

        Parameters
        ----------
        start : State, optional
            Where to start (warm); the previous solution, else neutral.
        guess : array_like, optional
            A predicted solution; reached from ``start`` by continuation first.
        max_iterations : int
            Newton iterations before giving up (with ``start``: a caller that only
            needs to know whether a nearby target converges quickly, as the limit
            search along a ray, stops early).

        Raises
        ------
        NoSolution
            The iteration stalled (target outside the solvable region).
        """
        target = np.asarray(tilt, dtype=float)
        state = start if start is not None else (self._last or self.neutral)
        try:
            return self._solve_from(target, log_k, state, guess, self._k_row, max_iterations)
        except NoSolution:
            if start is not None:
                raise
        # A warm start with its Broyden row can circle a kink of log K (a contact
        # closing) without converging; the answer must not depend on what was solved
        # before: retry once from neutral with a fresh row, then bracket on the screw.
        if state is not self.neutral:
            with contextlib.suppress(NoSolution):
                return self._solve_from(target, log_k, self.neutral, guess, None)
        state = self.solve_on_screw(target, log_k)
        self._last, self._k_row = state, None
        return state

    def solve_on_screw(self, tilt: ArrayLike, log_k: float, start: State | None = None
                       ) -> State:
        """:meth:`solve` by holding the tilt at each screw position, and an Illinois
        search on the screw.

        The fallback of :meth:`solve` where Newton does not converge: log K rises
        steeply where a contact closes (the contact's penalty stiffness), so a secant
        row can step over the target for ever; at a fixed tilt log K rises with the
        screw travel, so a bracket found by marching cannot miss.

        Parameters
        ----------
        tilt : array_like, shape (2,)
            [rad].
        log_k : float
            Natural log of the radial stiffness [N/m].
        start : State, optional
            Where the march along the screw begins (its screw position, the tilt
            reached from it); neutral when None.

        Raises
        ------
        NoSolution
            No screw position in :meth:`d3_window` reaches the stiffness at the tilt.
        """
        target = np.asarray(tilt, dtype=float)
        j = self._screw[0]
        lo, hi = self.d3_window()
        # March from the tilt at the start's screw position towards the target's side
        # in 1 mm steps (halved where a step fails) until log K crosses the target.
        start = self.neutral if start is None else start
        here = self.solve_tilt(target, float(start.motors[j]), start)
        up = here.log_k < log_k
        step = 1e-3 if up else -1e-3
        sa = sb = here
        while True:
            d = float(sa.motors[j]) + step
            if not lo <= d <= hi:
                raise NoSolution("no screw position reaches the stiffness at this tilt")
            try:
                sb = self.solve_tilt(target, d, sa)
            except NoSolution:
                step *= 0.5
                if abs(step) < 1e-9:
                    raise NoSolution("no screw position reaches the stiffness at this "
                                     "tilt") from None
                continue
            if (sb.log_k >= log_k) == up:
                break
            sa = sb
        if not up:
            sa, sb = sb, sa
        # Illinois on the bracket [sa, sb]; fa, fb are the (possibly halved) weights.
        fa, fb = sa.log_k - log_k, sb.log_k - log_k
        side = 0
        for _ in range(100):
            if abs(sa.log_k - log_k) <= LOG_STIFFNESS_TOLERANCE:
                return sa
            if abs(sb.log_k - log_k) <= LOG_STIFFNESS_TOLERANCE:
                return sb
            a, b = float(sa.motors[j]), float(sb.motors[j])
            if abs(b - a) < 1e-13:
                break
            c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
            if not min(a, b) < c < max(a, b):
                c = 0.5 * (a + b)
            sc = self.solve_tilt(target, c, sa)
            fc = sc.log_k - log_k
            if fc <= 0.0:
                sa, fa = sc, fc
                if side == -1:
                    fb *= 0.5
                side = -1
            else:
                sb, fb = sc, fc
                if side == 1:
                    fa *= 0.5
                side = 1
        raise NoSolution("no screw position reaches the stiffness at this tilt")

    def _solve_from(self, target: FloatArray, log_k: float, state: State,
                    guess: ArrayLike | None, k_row: FloatArray | None,
                    max_iterations: int = _MAX_ITERATIONS) -> State:
        """Newton from ``state`` (see :meth:`solve`)."""
        if guess is None:
            guess = self.predict(target, log_k, state)
        # If the guess cannot be reached, Newton's damped steps from ``state`` are
        # the continuation.
        with contextlib.suppress(NoSolution):
            state = self.reach(np.asarray(guess, dtype=float), state)
        k_row = k_row if k_row is not None else self._initial_k_row(state)
        for _ in range(max_iterations):
            r = np.concatenate([state.tilt - target, [state.log_k - log_k]])
            if (np.max(np.abs(r[:2])) <= TILT_TOLERANCE_RAD
                    and abs(r[2]) <= LOG_STIFFNESS_TOLERANCE):
                self._last, self._k_row = state, k_row
                return state
            J = np.vstack([state.tilt_jacobian(self.actuation), k_row])
            try:
                step = -np.linalg.solve(J, r)
            except np.linalg.LinAlgError as exc:
                raise NoSolution("singular Jacobian") from exc
            ratio = float(np.max(np.abs(step) / self._max_step))
            if ratio > 1.0:
                step /= ratio
            for _ in range(_MAX_HALVINGS):
                try:
                    new = self.evaluate(state.motors + step, state.eq)
                except NoSolution:
                    step *= 0.5
                    continue
                break
            else:
                raise NoSolution(
                    f"no solvable state towards the target from motors {state.motors.tolist()}"
                )
            # Broyden update of the stiffness row, in tendon-length units.
            dz = step * self._scale
            k_row = k_row + ((new.log_k - state.log_k) - k_row @ step) * dz / (dz @ dz) \
                * self._scale
            state = new
        raise NoSolution(f"no convergence in {max_iterations} iterations")

    # -- predictor -----------------------------------------------------------
    def _zero_tilt_profile(self) -> tuple[FloatArray, FloatArray]:
        """(d3 samples [m], log K at zero tilt): the stiffness axis of the predictor."""
        if self._profile is None:
            j = self._screw[0]
            d3s, logs = [0.0], [self.neutral.log_k]
            # Positive travel ends where a carried rest length would reach zero.
            carried = self.actuation.matrix[:, j] < 0.0
            zero = self.actuation.zero
            rest = self.actuation.rest_lengths_from_motors(zero)
            top = float(np.min(rest[carried] / -self.actuation.matrix[carried, j]))
            ups = np.append(np.arange(1e-3, 0.97 * top, 1e-3), [0.97 * top, 0.99 * top])
            for steps in (ups, -1e-3 * np.arange(1, 40)):
                st = self.neutral
                for d in steps:
                    m = zero.copy()
                    m[j] += d
                    try:
                        st = self.evaluate(m, st.eq)
                    except NoSolution:
                        break
                    if not st.eq.stable:
                        break
                    d3s.append(m[j])
                    logs.append(st.log_k)
            order = np.argsort(d3s)
            self._profile = (np.asarray(d3s)[order], np.asarray(logs)[order])
        return self._profile

    def predict(self, tilt: FloatArray, log_k: float, state: State) -> FloatArray:
        """A first guess: one Newton step from ``state`` with the zero-tilt stiffness curve."""
        d3s, logs = self._zero_tilt_profile()
        j = self._screw[0]
        m = state.motors.copy()
        Jt = state.tilt_jacobian(self.actuation)
        caps = [i for i in range(self.actuation.n_motors) if i != j]
        m[j] = float(np.interp(log_k, logs, d3s))
        dt = tilt - state.tilt - Jt[:, j] * (m[j] - state.motors[j])
        try:
            m[caps] = state.motors[caps] + np.linalg.solve(Jt[:, caps], dt)
        except np.linalg.LinAlgError:
            m[caps] = state.motors[caps]
        return m

    # -- tilt only, at a fixed screw position -------------------------------
    def solve_tilt(self, tilt: FloatArray, d3: float, start: State) -> State:
        """Capstan angles that reach ``tilt`` [rad] with the screw at ``d3`` [m]."""
        j = self._screw[0]
        if d3 == start.motors[j]:
            r0 = (start.tilt - tilt).tolist()
            if max(abs(r0[0]), abs(r0[1])) <= TILT_TOLERANCE_RAD:
                return start
        caps = self._caps
        m = start.motors.copy()
        m[j] = d3
        Jt = start._jac if start._jac is not None else start._jac_near
        if Jt is None:
            Jt = start.tilt_jacobian(self.actuation)
        try:
            m[caps] += self._solve2(
                Jt[:, caps], tilt - start.tilt - Jt[:, j] * (d3 - start.motors[j])
            )
        except np.linalg.LinAlgError as exc:
            raise NoSolution("singular tilt Jacobian") from exc
        state = self.reach(m, start)
        J = None
        for _ in range(_MAX_ITERATIONS):
            r = state.tilt - tilt
            if max(abs(float(r[0])), abs(float(r[1]))) <= TILT_TOLERANCE_RAD:
                if state._jac is None:
                    state._jac_near = J
                return state
            J = state.tilt_jacobian(self.actuation)
            try:
                step = -self._solve2(J[:, caps], r)
            except np.linalg.LinAlgError as exc:
                raise NoSolution("singular tilt Jacobian") from exc
            ratio = float(np.max(np.abs(step) / self._max_step[caps]))
            if ratio > 1.0:
                step /= ratio
            m = state.motors.copy()
            m[caps] += step
            state = self.reach(m, state)
        raise NoSolution(f"tilt not reached at d3 = {d3 * 1e3:.4g} mm")

    @staticmethod
    def _solve2(A: FloatArray, b: FloatArray) -> FloatArray:
        """``A⁻¹ b`` for the 2 × 2 capstan block of a tilt Jacobian, by Cramer's rule on
        plain floats (a fraction of ``np.linalg.solve``'s cost on a 2 × 2); raises
        ``np.linalg.LinAlgError`` when singular."""
        (a00, a01), (a10, a11) = A.tolist()
        b0, b1 = b.tolist()
        det = a00 * a11 - a01 * a10
        if det == 0.0 or not math.isfinite(det):
            raise np.linalg.LinAlgError("singular 2 x 2 tilt Jacobian")
        return np.array([(a11 * b0 - a01 * b1) / det, (a00 * b1 - a10 * b0) / det])

    def d3_window(self) -> tuple[float, float]:
        """Screw travel [m] searched for feasible states, motor limits applied.

        From 1.5 times the softest stable zero-tilt travel (a tilted palm can stay
        taut below it) to just short of where a carried rest length reaches zero.
        """
        if self._d3_window is None:
            d3s, _ = self._zero_tilt_profile()
            j = self._screw[0]
            zero = float(self.actuation.zero[j])
            lo = max(zero + 1.5 * (float(d3s[0]) - zero), float(self.limits.motor_lower[j]))
            hi = min(float(d3s[-1]), float(self.limits.motor_upper[j]))
            self._d3_window = (lo, hi)
        return self._d3_window
