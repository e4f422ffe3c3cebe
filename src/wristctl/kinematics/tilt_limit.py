"""The largest tilt along a ray at a radial stiffness: the bisection of
:meth:`~wristctl.kinematics.inverse.InverseKinematics.max_tilt`, with most of its
probes answered by a cheap margin instead of a stiffness-range search.

The question at one tilt ``s·u`` is whether the stiffness ``K`` lies in the range
reachable there (:meth:`~.stiffness_range.RangeSearching.stiffness_range`: a march
over the screw window and two refined bounds, about a hundred statics solves).  The
answer is the bisection's: the largest point of its dyadic grid on ``[0, limit]``
(spacing ``limit / 2**iterations``) where the range holds ``K``.  Where the range is
an interval of screw positions whose stiffness rises with the screw, the range holds
``K`` exactly where the exact inverse at ``(s·u, K)`` satisfies every constraint, so
the smallest scaled margin of that inverse solution (a few warm statics solves) is a
function whose root is the limit.  :func:`largest_tilt` brackets that root by
Illinois steps, each inverse solve warm-started from the solution at the feasible end
of the bracket (a continuation along the ray; the order of the solves is fixed, so
the answer does not depend on what was solved before), replays the bisection's
decisions against the bracket, and checks the two grid points the bisection would end
between with the range search itself.  A Newton solve that fails counts as
infeasible (beyond the limit the inverse mostly has no solution); when the check
disagrees, the prediction runs again with a march along the screw wherever Newton
fails (it circles where a contact closes, on the feasible side too), and when the
check disagrees again (the margin and the range part ways: another equilibrium
branch, a range that is not an interval), the bisection runs on the range search as
before, reusing the answers it already has.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from wristctl.kinematics.exact import ExactSolver
from wristctl.kinematics.state import NoSolution, State

FloatArray = NDArray[np.float64]

#: Illinois steps before the bisection's replay (each one inverse solve).  The margin
#: is smooth between changes of the binding constraint, so a handful bring the
#: bracket below one grid spacing; the replay solves any midpoint still inside it.
_MAX_ILLINOIS_STEPS = 12
#: Newton iterations an inverse solve of the margin may take: from the solution at
#: the feasible end of the bracket one converges in two to five; beyond the limit the
#: inverse often has no solution and would spend the solver's full forty finding out
#: (a failure counts as infeasible, and the range search checks the answer).
_MARGIN_ITERATIONS = 10


def bisect_tilt(holds: Callable[[float], bool], limit_rad: float, iterations: int) -> float:
    """The bisection on ``[0, limit_rad]`` for the largest tilt where ``holds``.

    Assumes the tilts that hold form an interval from zero.  Returns NaN when zero
    does not hold, ``limit_rad`` when it holds, else the last holding midpoint.

    Parameters
    ----------
    holds : callable
        ``holds(s [rad]) -> bool``.
    limit_rad : float
        Largest tilt looked at [rad].
    iterations : int
        Halvings of the bracket (resolution ``limit_rad / 2**iterations``).
    """
    if not holds(0.0):
        return math.nan
    if holds(limit_rad):
        return limit_rad
    lo, hi = 0.0, limit_rad
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if holds(mid):
            lo = mid
        else:
            hi = mid
    return lo


def largest_tilt(exact: ExactSolver, direction_rad: float, stiffness_N_per_m: float,
                 in_range: Callable[[float], bool], limit_rad: float, iterations: int
                 ) -> float:
    """:func:`bisect_tilt` of ``in_range`` along azimuth ``direction_rad``, probing
    ``in_range`` at the two tilts the bisection ends between (four where the first
    prediction misses) instead of ``iterations + 2``.

    Parameters
    ----------
    exact : ExactSolver
        The solver whose inverse gives the margin; its warm start (the last
        solution) is restored on return, so ``in_range``, which searches from it,
        sees the solver as the caller left it.
    direction_rad : float
        Azimuth ``a`` of the ray ``s·(cos a, sin a)`` [rad].
    stiffness_N_per_m : float
        The radial stiffness ``K`` [N/m].
    in_range : callable
        ``in_range(s [rad]) -> bool``: whether the stiffness range at ``s·u`` holds
        ``K`` (the bisection's predicate).
    limit_rad : float
        Largest tilt looked at [rad].
    iterations : int
        The bisection's halvings.

    Returns
    -------
    float
        The largest tilt [rad] on the bisection's grid where ``in_range`` holds (the
        bisection's answer whenever the tilts that hold form an interval from zero);
        NaN when ``K`` is not reachable at zero tilt.
    """
    known: dict[float, bool] = {}

    def holds(s: float) -> bool:
        if s not in known:
            known[s] = bool(in_range(s))
        return known[s]

    # The bisection asks first whether zero holds; where the prediction ends above
    # zero, the tilt it checks holding answers that too (the tilts that hold form an
    # interval from zero, the bisection's own premise).
    # First with Newton alone (a failure counts as infeasible: beyond the limit the
    # inverse mostly has no solution, and the march along the screw that would tell
    # is the costlier part); where that prediction does not check out, with the
    # march where Newton fails (near a closing contact the feasible side fails too).
    for on_screw in (False, True):
        with exact.kept_warm_start():
            lo, hi = _predicted_bracket(exact, direction_rad, math.log(stiffness_N_per_m),
                                        limit_rad, iterations, on_screw)
        if lo is None:
            break
        if hi is None:  # the margin holds at the limit itself
            if holds(limit_rad):
                return limit_rad
        elif lo == 0.0:
            if not holds(hi):
                return 0.0 if holds(0.0) else math.nan
        elif holds(lo) and not holds(hi):
            return lo
    return bisect_tilt(holds, limit_rad, iterations)


def _predicted_bracket(exact: ExactSolver, direction_rad: float, log_k: float,
                       limit_rad: float, iterations: int, on_screw: bool
                       ) -> tuple[float | None, float | None]:
    """The bisection's last bracket ``(lo, hi)`` predicted from the inverse's margin
    (``on_screw``: where Newton fails, :meth:`~.exact.ExactSolver.solve_on_screw`).

    ``(None, None)`` when the margin cannot predict (the inverse fails or is
    infeasible at zero tilt); ``(limit_rad, None)`` when the margin holds at the limit.
    """
    u = np.array([math.cos(direction_rad), math.sin(direction_rad)])

    def margin(s: float, start: State) -> tuple[float, State | None]:
        """The smallest scaled margin of the inverse at ``s·u`` (−inf: no solution)."""
        try:
            st = exact.solve(s * u, log_k, start=start, max_iterations=_MARGIN_ITERATIONS)
        except NoSolution:
            if not on_screw:
                return -math.inf, None
            # Newton circles where a contact closes: the march along the screw from
            # the start's screw position cannot miss the stiffness if it is there.
            try:
                st = exact.solve_on_screw(s * u, log_k, start)
            except NoSolution:
                return -math.inf, None
        return exact.score(st), st

    fa, sa = margin(0.0, exact.neutral)
    if sa is None or fa < 0.0:
        return None, None
    # The far end is taken as infeasible without a solve (a limit beyond the search is
    # rare, and a solve there the costliest: the replay below checks it).  Illinois on
    # [a, b] once both ends have a margin: regula falsi that halves the weight of an
    # end kept twice; before that (the far end has no solution, no margin to
    # interpolate), the secant through the last two feasible points, extrapolated,
    # and a bisection step before there are two.
    a, b = 0.0, limit_rad
    h = limit_rad / 2.0 ** iterations
    wa, wb, side = fa, -math.inf, 0
    before: tuple[float, float] | None = None  # the feasible point before a
    for _ in range(_MAX_ILLINOIS_STEPS):
        if b - a <= h:
            break
        c = 0.5 * (a + b)
        if math.isfinite(wb) and wa != wb:
            c = b - wb * (b - a) / (wb - wa)
        elif before is not None and fa < before[1]:
            c = a - fa * (a - before[0]) / (fa - before[1])
        # Keep the step inside, off the ends (a kink of the margin, a change of the
        # binding constraint, can put the secant's root at an end), and a quarter of
        # a grid step from them: a step that lands on the right side closes the
        # bracket instead of creeping up on the root.  An extrapolation that
        # reaches the far end bisects instead: clamped there, it would creep down
        # from an end with no solution.
        off = max(1e-3 * (b - a), 0.25 * h)
        if not math.isfinite(wb) and c >= b - off:
            c = 0.5 * (a + b)
        c = min(max(c, a + off), b - off)
        fc, sc = margin(c, sa)
        if fc >= 0.0:
            assert sc is not None
            before = (a, fa)
            a, fa, sa, wa = c, fc, sc, fc
            if side == 1:
                wb *= 0.5
            side = 1
        else:
            b, wb = c, fc
            if side == -1:
                wa *= 0.5
            side = -1
    # The bisection's own midpoints, decided by the bracket where it decides them.
    lo, hi = 0.0, limit_rad
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        if mid <= a:
            lo = mid
        elif mid >= b:
            hi = mid
        else:
            fm, sm = margin(mid, sa)
            if fm >= 0.0:
                assert sm is not None
                a, sa, lo = mid, sm, mid
            else:
                b, hi = mid, mid
    if hi == limit_rad and margin(limit_rad, sa)[0] >= 0.0:
        return limit_rad, None
    return lo, hi
