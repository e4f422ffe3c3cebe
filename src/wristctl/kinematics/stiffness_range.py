"""The radial stiffness reachable at a tilt: the exact inverse's search along the
screw (:class:`RangeSearching`, the methods :class:`~wristctl.kinematics.exact.ExactSolver`
has for it) and its results.

At one tilt the screw window is sampled, each sample solved for the tilt; the
feasible stretch (every constraint holding) on the branch of the softest state is
bracketed and its ends refined where a constraint becomes binding.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.kinematics.constraints import Constraint, ConstraintName, motor_range
from wristctl.kinematics.state import NoSolution, State

FloatArray = NDArray[np.float64]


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


class RangeSearching:
    """The stiffness-range search of :class:`~wristctl.kinematics.exact.ExactSolver`
    (a base class of it: these methods use its solves, margins and screw window)."""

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
        feasible point closes the bracket.  A secant step that lands just beyond the
        contact (it lands close to the root: the gap is nearly linear in the screw) is
        followed by a probe a hundredth of the bracket back inside (at least 0.9 of
        the tolerance), not at its middle: the next secant then extrapolates from a
        feasible point close to the root, and the bracket shrinks a hundredfold per
        pair of probes instead of halving.
        """
        j = self._screw[0]
        tol = 1e-10
        a, fa, sa = float(inside.motors[j]), self.score(inside), inside
        b = outside_d3
        fb, kink = (-1.0, False) if outside is None else self._score_kink(outside)
        wa, wb = fa, fb  # Illinois weights
        prev: tuple[float, float] | None = None  # the feasible point before a
        side = 0
        overshot = False  # the last probe was a secant step that landed past the contact
        for _ in range(60):
            if abs(b - a) <= tol:
                break
            c = math.nan
            from_state = sa
            secant = False
            if near is not None:
                c = float(near.motors[j]) if guess is None else guess
                if not min(a, b) < c < max(a, b):
                    c = float(near.motors[j])
                from_state, near = near, None
            elif not kink:
                c = b - wb * (b - a) / (wb - wa) if wb != wa else c
            elif overshot:
                c = b + math.copysign(max(0.9 * tol, 0.01 * abs(a - b)), a - b)
            elif prev is not None and fa != prev[1]:
                c = a - fa * (a - prev[0]) / (fa - prev[1])
                if abs(c - a) < 0.5 * tol:
                    c = a + math.copysign(0.9 * tol, b - a)
                secant = True
            if not min(a, b) < c < max(a, b):
                c, secant = 0.5 * (a + b), False
            try:
                sc = self.solve_tilt(tilt, c, from_state)
                fc, kc = self._score_kink(sc)
            except NoSolution:
                sc, fc, kc = None, -1.0, False
            overshot = secant and fc < 0.0 and kc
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
