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
from collections.abc import Sequence
from dataclasses import dataclass, field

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
from wristctl.statics.model import EquilibriumResult, WristModel
from wristctl.statics.rotations import tilt_of_rotation, tilt_rotation_jacobian

FloatArray = NDArray[np.float64]

TILT_TOLERANCE_RAD = 1e-9
"""Newton stops when the tilt residual is below this [rad] (the contract is 1e-6)."""
LOG_STIFFNESS_TOLERANCE = 1e-9
"""…and the relative stiffness residual below this."""

_MAX_ITERATIONS = 40
_MAX_HALVINGS = 10
_MAX_CAPSTAN_STEP_RAD = 0.35
_MAX_SCREW_STEP_M = 0.002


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


@dataclass(frozen=True)
class StiffnessRange:
    """Radial stiffness reachable at one tilt with every constraint satisfied.

    Attributes
    ----------
    k_min_N_per_m, k_max_N_per_m : float
        Bounds [N/m]; NaN when the tilt is unreachable at any stiffness.
    d3_min_m, d3_max_m : float
        Screw travel at the bounds [m].
    binding_min, binding_max : Constraint or str
        The constraint that sets each bound (:data:`~.constraints.ConstraintName`).
    """

    k_min_N_per_m: float
    k_max_N_per_m: float
    d3_min_m: float
    d3_max_m: float
    binding_min: ConstraintName
    binding_max: ConstraintName

    @property
    def empty(self) -> bool:
        """True when no stiffness is reachable at this tilt."""
        return not math.isfinite(self.k_min_N_per_m)

    def contains(self, k: float, rtol: float = 0.0) -> bool:
        """True when ``k`` [N/m] lies in the range (widened by ``rtol``)."""
        return (not self.empty and self.k_min_N_per_m * (1 - rtol) <= k
                <= self.k_max_N_per_m * (1 + rtol))


@dataclass(frozen=True)
class RangeSearch:
    """An :meth:`ExactSolver.search_range` result: the range and the states behind it.

    Attributes
    ----------
    range : StiffnessRange
    low, high : State or None
        The states at the two bounds (None when the range is empty).
    samples : tuple of (State or None)
        The states solved at the screw samples (None where the solve failed or was
        skipped; empty when the range is): warm starts for a nearby tilt.
    """

    range: StiffnessRange
    low: State | None
    high: State | None
    samples: tuple[State | None, ...]


class ExactSolver:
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
              guess: ArrayLike | None = None) -> State:
        """Motor state whose tilt is ``tilt`` [rad] and radial stiffness ``exp(log_k)`` [N/m].

        Parameters
        ----------
        start : State, optional
            Where to start (warm); the previous solution, else neutral.
        guess : array_like, optional
            A predicted solution; reached from ``start`` by continuation first.

        Raises
        ------
        NoSolution
            The iteration stalled (target outside the solvable region).
        """
        target = np.asarray(tilt, dtype=float)
        state = start if start is not None else (self._last or self.neutral)
        try:
            return self._solve_from(target, log_k, state, guess, self._k_row)
        except NoSolution:
            if start is not None:
                raise
        # A warm start with its Broyden row can circle a kink of log K (a contact
        # closing) without converging; the answer must not depend on what was solved
        # before: retry once from neutral with a fresh row, then bracket on the screw.
        if state is not self.neutral:
            with contextlib.suppress(NoSolution):
                return self._solve_from(target, log_k, self.neutral, guess, None)
        state = self._solve_on_screw(target, log_k)
        self._last, self._k_row = state, None
        return state

    def _solve_on_screw(self, target: FloatArray, log_k: float) -> State:
        """The tilt held at each screw position, and an Illinois search on the screw.

        The fallback of :meth:`solve` where Newton does not converge: log K rises
        steeply where a contact closes (the contact's penalty stiffness), so a secant
        row can step over the target for ever; at a fixed tilt log K rises with the
        screw travel, so a bracket found by marching cannot miss.
        """
        j = self._screw[0]
        lo, hi = self.d3_window()
        # March from the tilt at the neutral screw position towards the target's side
        # in 1 mm steps (halved where a step fails) until log K crosses the target.
        here = self.solve_tilt(target, float(self.neutral.motors[j]), self.neutral)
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
                    guess: ArrayLike | None, k_row: FloatArray | None) -> State:
        """Newton from ``state`` (see :meth:`solve`)."""
        if guess is None:
            guess = self.predict(target, log_k, state)
        # If the guess cannot be reached, Newton's damped steps from ``state`` are
        # the continuation.
        with contextlib.suppress(NoSolution):
            state = self.reach(np.asarray(guess, dtype=float), state)
        k_row = k_row if k_row is not None else self._initial_k_row(state)
        for _ in range(_MAX_ITERATIONS):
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
        raise NoSolution(f"no convergence in {_MAX_ITERATIONS} iterations")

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

    # -- reachable stiffness at a tilt -------------------------------------
    def stiffness_range(self, tilt: ArrayLike, samples: int = 15) -> StiffnessRange:
        """The radial stiffness reachable at ``tilt`` [rad] (every constraint holding)."""
        return self.search_range(tilt, samples).range

    def search_range(self, tilt: ArrayLike, samples: int = 15,
                     warm: RangeSearch | None = None, trend: RangeSearch | None = None, *,
                     recheck_empty: bool = True) -> RangeSearch:
        """:meth:`stiffness_range` with the states behind it.

        The screw window (:meth:`d3_window`) is sampled at ``samples`` evenly spaced
        positions, the capstans solved for ``tilt`` at each (a march from the sample
        nearest the warm start outwards), and the first and last feasible samples are
        refined to the bounds.

        Parameters
        ----------
        tilt : array_like, shape (2,)
            [rad].
        samples : int
            Screw positions sampled.
        warm : RangeSearch, optional
            A search at a nearby tilt with the same ``samples``: each sample starts
            from the state at its own screw position there (a short continuation in
            tilt) instead of marching along the screw, samples with no solution there
            are skipped, and each bound's search probes the nearby bound first.  The
            sample the search without ``warm`` begins with is solved as it would be,
            and where the two disagree (another equilibrium branch, near a contact)
            the search is done without ``warm``.
        trend : RangeSearch, optional
            The search before ``warm`` on a line through ``tilt`` at the same spacing:
            the bounds are first probed where they extrapolate to linearly.
        recheck_empty : bool
            Search a tilt found empty from ``warm`` again without it (from the last
            solution and from neutral), so that an empty answer does not depend on the
            warm start.  The table build, whose warm start is the neighbouring column
            (a continuation across the grid), passes False: that re-search is most of
            the cost of an unreachable column.
        """
        t = np.asarray(tilt, dtype=float)
        lo, hi = self.d3_window()
        start = self._last or self.neutral
        res = None
        if warm is not None and len(warm.samples) == samples:
            res = self._range_on(t, lo, hi, samples, start, warm, trend)
            if res is None and not recheck_empty:
                return self._empty()
            if res is not None and not self._same_branch(t, lo, hi, samples, start, res):
                res = None
        if res is None:
            res = self._range_on(t, lo, hi, samples, start)
        if res is None and start is not self.neutral:
            # The march from the last solution can land on a branch that is not the
            # mechanism's (e.g. from a tilt resting on a contact back to zero tilt);
            # the answer must not depend on what was solved before: retry from neutral.
            res = self._range_on(t, lo, hi, samples, self.neutral)
        return self._empty() if res is None else res

    def _empty(self) -> RangeSearch:
        """The search result of an unreachable tilt (``_why_empty`` the reason)."""
        return RangeSearch(StiffnessRange(math.nan, math.nan, math.nan, math.nan,
                                          self._why_empty, self._why_empty), None, None, ())

    def _same_branch(self, tilt: FloatArray, lo: float, hi: float, samples: int,
                     start: State, found: RangeSearch) -> bool:
        """Whether a warm-started search follows the branch of the search without it.

        Near a body contact the same motors can hold the palm free or resting on the
        contact, and a continuation in tilt from the neighbouring column can end on
        the other branch than the march from ``start``.  The march begins with the
        sample nearest ``start``'s screw position, solved from ``start``: solved the
        same way here, it must agree with the warm start's state at that sample.
        """
        j = self._screw[0]
        grid = np.linspace(lo, hi, samples)
        mid = int(np.argmin(np.abs(grid - start.motors[j])))
        ours = found.samples[mid]
        if ours is None:  # skipped: reach it from the nearest sample solved, along the screw
            solved = [i for i, st in enumerate(found.samples) if st is not None]
            near = found.samples[min(solved, key=lambda i: abs(i - mid))] if solved else None
            try:
                ours = None if near is None else self.solve_tilt(tilt, float(grid[mid]), near)
            except NoSolution:
                ours = None
        try:
            theirs = self.solve_tilt(tilt, float(grid[mid]), start)
        except NoSolution:
            return ours is None
        return ours is not None and bool(np.max(np.abs(ours.motors - theirs.motors)) < 1e-6)

    def reachable(self, tilt: ArrayLike, samples: int = 15) -> bool:
        """True when :meth:`stiffness_range` at ``tilt`` [rad] is not empty.

        The same search, stopped at the first feasible state (the bounds are not
        refined).
        """
        t = np.asarray(tilt, dtype=float)
        lo, hi = self.d3_window()
        start = self._last or self.neutral
        if self._feasible_state(t, np.linspace(lo, hi, samples), start) is not None:
            return True
        return (start is not self.neutral
                and self._feasible_state(t, np.linspace(lo, hi, samples),
                                         self.neutral) is not None)

    _why_empty: ConstraintName = Constraint.TILT

    def _march(self, tilt: FloatArray, grid: FloatArray, start: State,
               warm: Sequence[State | None] | None, stop_at_feasible: bool
               ) -> tuple[list[State | None], FloatArray]:
        """The capstans solved for ``tilt`` at each screw sample, and their scores.

        A march from the sample nearest ``start``'s screw position outwards, each
        solve starting from the previous sample's state, or from ``warm[i]`` (the same
        sample at a nearby tilt) when given; then a sample without a solution at the
        nearby tilt is skipped (:meth:`_range_on` checks the bounds that rest on a
        skipped sample).  With ``stop_at_feasible``, the march ends at the first
        feasible state.
        """
        j = self._screw[0]
        samples = grid.size
        mid = int(np.argmin(np.abs(grid - start.motors[j])))
        states: list[State | None] = [None] * samples
        scores = np.full(samples, -np.inf)
        for order in (range(mid, samples), range(mid - 1, -1, -1)):
            st = start
            for i in order:
                near = None if warm is None else warm[i]
                if near is None and warm is not None:
                    continue  # no solution here at the nearby tilt
                try:
                    new = self.solve_tilt(tilt, float(grid[i]), st if near is None else near)
                except NoSolution:
                    if near is None:
                        continue
                    try:
                        new = self.solve_tilt(tilt, float(grid[i]), st)
                    except NoSolution:
                        continue
                states[i], scores[i] = new, self.score(new)
                st = new
                if stop_at_feasible and scores[i] >= 0.0:
                    return states, scores
        return states, scores

    def _feasible_state(self, tilt: FloatArray, grid: FloatArray, start: State
                        ) -> State | None:
        """A feasible state at ``tilt`` (a sample, or the golden-section search's)."""
        states, scores = self._march(tilt, grid, start, None, True)
        best = int(np.argmax(scores))
        st_best = states[best]
        if st_best is None:
            return None
        if scores[best] >= 0.0:
            return st_best
        return self._maximise_score(tilt, grid, best, st_best)

    def _range_on(self, tilt: FloatArray, lo: float, hi: float, samples: int,
                  start: State, warm: RangeSearch | None = None,
                  trend: RangeSearch | None = None) -> RangeSearch | None:
        j = self._screw[0]
        grid = np.linspace(lo, hi, samples)
        # Where the bounds are expected: the warm start's, extrapolated along the trend.
        guess: tuple[float, float] | None = None
        if warm is not None and warm.low is not None and warm.high is not None:
            g_lo, g_hi = float(warm.low.motors[j]), float(warm.high.motors[j])
            if trend is not None and trend.low is not None and trend.high is not None:
                g_lo, g_hi = (2.0 * g_lo - float(trend.low.motors[j]),
                              2.0 * g_hi - float(trend.high.motors[j]))
            guess = (g_lo, g_hi)
        states, scores = self._march(tilt, grid, start,
                                     None if warm is None else warm.samples, False)
        marched = tuple(states)
        feasible = np.flatnonzero(scores >= 0.0)
        self._why_empty = Constraint.TILT
        if feasible.size == 0:
            best = int(np.argmax(scores))
            if not np.isfinite(scores[best]):
                self._why_empty = Constraint.NO_EQUILIBRIUM
                return None
            st_best = states[best]
            assert st_best is not None
            found = self._maximise_score(tilt, grid, best, st_best)
            if found is None:
                self._why_empty = self.binding(st_best)
                return None
            i_lo = i_hi = best
            low_state = high_state = found
        else:
            i_lo, i_hi = int(feasible[0]), int(feasible[-1])
            low_state, high_state = states[i_lo], states[i_hi]
            assert low_state is not None and high_state is not None
        # A bound that runs into a sample without a solution (skipped as unsolvable
        # at the warm start's tilt, or failed) may belong further out.
        suspect = False
        if i_lo > 0:
            low_state = self._boundary(tilt, low_state, float(grid[i_lo - 1]),
                                       states[i_lo - 1], None if warm is None else warm.low,
                                       None if guess is None else guess[0])
            suspect = (states[i_lo - 1] is None
                       and abs(float(low_state.motors[j]) - float(grid[i_lo - 1])) <= 2e-10)
        if i_hi < samples - 1:
            high_state = self._boundary(tilt, high_state, float(grid[i_hi + 1]),
                                        states[i_hi + 1], None if warm is None else warm.high,
                                        None if guess is None else guess[1])
            suspect = suspect or (
                states[i_hi + 1] is None
                and abs(float(high_state.motors[j]) - float(grid[i_hi + 1])) <= 2e-10)
        if suspect and warm is not None:  # search without the warm start
            return self._range_on(tilt, lo, hi, samples, start)
        rng = StiffnessRange(
            math.exp(low_state.log_k), math.exp(high_state.log_k),
            float(low_state.motors[j]), float(high_state.motors[j]),
            self.binding(low_state) if i_lo > 0 else motor_range(self.limits.motor_names[j])
            if math.isfinite(self.limits.motor_lower[j]) else self.binding(low_state),
            self.binding(high_state) if i_hi < samples - 1
            else motor_range(self.limits.motor_names[j])
            if math.isfinite(self.limits.motor_upper[j]) else self.binding(high_state),
        )
        return RangeSearch(rng, low_state, high_state, marched)

    def _maximise_score(self, tilt: FloatArray, grid: FloatArray, best: int,
                        state: State) -> State | None:
        """Golden-section search for a feasible screw position near sample ``best``
        (each step keeps one of its two interior points and solves the other)."""
        a = float(grid[max(best - 1, 0)])
        b = float(grid[min(best + 1, grid.size - 1)])
        g = (math.sqrt(5.0) - 1.0) / 2.0
        try:
            c, d = b - g * (b - a), a + g * (b - a)
            sc = self.solve_tilt(tilt, c, state)
            sd = self.solve_tilt(tilt, d, sc)
            fc, fd = self.score(sc), self.score(sd)
            for _ in range(30):
                if fc >= 0.0:
                    return sc
                if fd >= 0.0:
                    return sd
                if fc > fd:  # keep [a, d]: the old c is the new d
                    b, d, sd, fd = d, c, sc, fc
                    c = b - g * (b - a)
                    sc = self.solve_tilt(tilt, c, sd)
                    fc = self.score(sc)
                else:  # keep [c, b]: the old d is the new c
                    a, c, sc, fc = c, d, sd, fd
                    d = a + g * (b - a)
                    sd = self.solve_tilt(tilt, d, sc)
                    fd = self.score(sd)
        except NoSolution:
            return None
        return None

    def _boundary(self, tilt: FloatArray, inside: State, outside_d3: float,
                  outside: State | None, near: State | None = None,
                  guess: float | None = None) -> State:
        """The last feasible state on the screw, within 1e-10 m of an infeasible one.

        ``outside``: the infeasible state at ``outside_d3`` (None: no solution there).
        ``near``: the bound at a nearby tilt, the warm start of the first probe, at
        ``guess`` (the bound's expected screw position [m]) or at its own.

        Illinois (regula falsi that halves the weight of an end point kept twice) on
        the scaled margin, except beyond a closing body contact: there the margin is
        the penetration of the contact's penalty, which hardly moves, so the step is
        the secant through the last two feasible points (bisection until there are
        two), and once it moves less than the tolerance a probe just past the
        feasible point closes the bracket.
        """
        j = self._screw[0]
        tol = 1e-10
        a, fa, sa = float(inside.motors[j]), self.score(inside), inside
        b = outside_d3
        fb, kink = (-1.0, False) if outside is None else self._score_kink(outside)
        wa, wb = fa, fb  # Illinois weights
        prev: tuple[float, float] | None = None  # the feasible point before a
        side = 0
        for _ in range(60):
            if abs(b - a) <= tol:
                break
            c = math.nan
            from_state = sa
            if near is not None:
                c = float(near.motors[j]) if guess is None else guess
                if not min(a, b) < c < max(a, b):
                    c = float(near.motors[j])
                from_state, near = near, None
            elif not kink:
                c = b - wb * (b - a) / (wb - wa) if wb != wa else c
            elif prev is not None and fa != prev[1]:
                c = a - fa * (a - prev[0]) / (fa - prev[1])
                if abs(c - a) < 0.5 * tol:
                    c = a + math.copysign(0.9 * tol, b - a)
            if not min(a, b) < c < max(a, b):
                c = 0.5 * (a + b)
            try:
                sc = self.solve_tilt(tilt, c, from_state)
                fc, kc = self._score_kink(sc)
            except NoSolution:
                sc, fc, kc = None, -1.0, False
            if fc >= 0.0:
                assert sc is not None
                prev = (a, fa)
                a, fa, sa, wa = c, fc, sc, fc
                if side == 1:
                    wb *= 0.5
                side = 1
            else:
                b, fb, wb, kink = c, fc, fc, kc
                if side == -1:
                    wa *= 0.5
                side = -1
        return sa

    def _score_kink(self, state: State) -> tuple[float, bool]:
        """:meth:`score`, and whether a loaded body contact sets it (negative gap)."""
        mg = self.margins(state)
        g = mg.scaled_min(self._motor_scale)
        contact = min(mg.contact_gap_m / 1e-3, 1e9)
        return g, g < 0.0 and contact == g
