"""The control tick's safety checks: feedback (stale, drive error bits, non-finite,
following error) and the commanded setpoint (finite, motor ranges, statics-predicted
tendon tensions and remaining lengths).

A failed check raises :class:`SafetyFault`, whose message says which check failed and
by how much; the controller answers it with a controlled stop.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np
from numpy.typing import NDArray

from wristctl.canbus.driver import MotorDriver
from wristctl.control.plan import SafetyLimits
from wristctl.control.predictor import Prediction, StaticsPredictor
from wristctl.errors import WristError

FloatArray = NDArray[np.float64]


class SafetyFault(WristError):
    """A safety check failed during motion (the message says which and by how much).

    Attributes
    ----------
    check : str
        Which: ``"stale"``, ``"drive error"``, ``"non-finite feedback"``, ``"following
        error"`` or ``"setpoint"`` (the setpoint's limits).
    motors : tuple of str
        The motors it failed on (empty when it is not about one).
    """

    def __init__(self, message: str, check: str = "setpoint",
                 motors: tuple[str, ...] = ()) -> None:
        super().__init__(message)
        self.check, self.motors = check, motors


def first_errors(text: str, keep: int = 3) -> str:
    """A drive's decoded errors (``"NAME (text); ..."``), at most ``keep`` of them and
    how many more: a drive (or a spoofed frame) reporting every bit would otherwise
    make a fault line of ~2000 characters.

    Parameters
    ----------
    text : str
        The drive's ``error_text``.
    keep : int
        Errors named in full.
    """
    parts = text.split("; ")
    if len(parts) <= keep:
        return text
    return "; ".join(parts[:keep]) + f"; and {len(parts) - keep} more"


def all_finite(a: list[float], b: list[float]) -> bool:
    """Whether every value of ``a`` and ``b`` is finite.

    A NaN or an infinity makes the sum of all values non-finite (NaN propagates, and
    opposite infinities give NaN), so one sum decides for the finite lists the tick
    checks; only a non-finite sum, which finite values give when it overflows, is
    decided value by value.

    Parameters
    ----------
    a, b : list of float
        Any values (the checks pass positions and velocities, in joint units).
    """
    if math.isfinite(sum(a) + sum(b)):
        return True
    finite = math.isfinite
    return all(map(finite, a)) and all(map(finite, b))


class FeedbackCheck:
    """Fill the feedback arrays from the driver and check that the feedback is fresh,
    free of drive errors and finite (:meth:`fresh`).

    Homing (:mod:`wristctl.calibration.zero`) checks this alone and guards its travel;
    the control tick adds the following error (:class:`FollowingCheck`).

    Parameters
    ----------
    driver : MotorDriver
    fb, fbv, iq : ndarray, shape (n_motors,)
        Filled in place: positions [joint units], velocities [joint units/s], Iq [A].
    """

    def __init__(self, driver: MotorDriver, fb: FloatArray, fbv: FloatArray,
                 iq: FloatArray) -> None:
        self.driver = driver
        self.fb, self.fbv, self.iq = fb, fbv, iq
        # The driver's frame count when the arrays were last filled and passed
        # (-1: never, or unchecked), and their positions as floats.
        self.seen = -1
        self.positions: list[float] = []
        self._reported: set[str] = set()  # drives whose error is reported as a fault

    def fresh(self, now: float) -> list[float]:
        """Fill the arrays and check the feedback at ``now`` [s, clock]; returns the
        positions [joint units].

        Raises
        ------
        SafetyFault
            Stale feedback, a drive error or a non-finite value (its ``motors`` name
            every motor concerned, in configuration order).
        """
        d = self.driver
        seen = d.frames_handled
        if seen == self.seen:
            # No frame since the last check that passed: the arrays, the faults and the
            # finiteness are as they were; only the staleness moves with time.
            stale = d.stale_at(now)
            if stale:
                raise SafetyFault(f"stale feedback from {list(stale)} (older than the "
                                  "feedback timeout)", "stale", stale)
            return self.positions
        stale, faulted = d.feedback_into(self.fb, self.fbv, self.iq, now)
        if stale:
            raise SafetyFault(f"stale feedback from {list(stale)} (older than the "
                              "feedback timeout)", "stale", stale)
        if faulted:
            texts = [f"{n}: {first_errors(d.state(n, now).error_text)}" for n in faulted]
            raise SafetyFault(f"drive error: {'; '.join(texts)}", "drive error", faulted)
        # Scalar checks: numpy's per-call overhead dominates on three values.
        fb, fbv = self.fb.tolist(), self.fbv.tolist()
        if not all_finite(fb, fbv):
            raise SafetyFault(f"non-finite feedback: positions {fb}, velocities {fbv}",
                              "non-finite feedback", d.names)
        self.seen, self.positions = seen, fb
        return fb

    def record_only(self, now: float) -> str | None:
        """Fill the arrays without checking (a stop never raises on its feedback); the
        next check checks them again.  Returns :meth:`new_drive_errors` of the drives
        reporting an error."""
        faulted = self.driver.feedback_into(self.fb, self.fbv, self.iq, now)[1]
        self.seen = -1
        return self.new_drive_errors(now, faulted) if faulted else None

    def reported(self, motors: Iterable[str]) -> None:
        """Count the errors of ``motors`` as reported (a drive-error fault named them)."""
        self._reported.update(motors)

    def new_drive_errors(self, now: float, faulted: Iterable[str] | None = None) -> str | None:
        """The errors of the drives in ``faulted`` (default: every drive reporting one
        at ``now`` [s, clock]) not reported before, as ``"M1: DRV_FAULT (…)"``, each
        drive once; None when there are none.

        After a check trips, a drive error is news for the controlled stop: a drive
        that disarms under a moving setpoint shows a following error about as soon as
        its next heartbeat (100 ms at 10 Hz) reports the error, so either can come
        first on any rig, and the check that tripped first need not be the cause.
        """
        d = self.driver
        if faulted is None:
            faulted = [n for n in d.names if d.state(n, now).faulted]
        new = [n for n in faulted if n not in self._reported]
        if not new:
            return None
        self._reported.update(new)
        return "; ".join(f"{n}: {first_errors(d.state(n, now).error_text)}" for n in new)


class FollowingCheck(FeedbackCheck):
    """The control tick's feedback check: :meth:`FeedbackCheck.fresh`, then the
    following error against the setpoint.

    Parameters
    ----------
    driver, fb, fbv, iq
        As :class:`FeedbackCheck`.
    following_error : sequence of float
        Per motor, the largest allowed |setpoint − position| [joint units].
    following_max, following_sq : list of float
        The run's per-motor largest following error and sum of squares, updated.
    """

    def __init__(self, driver: MotorDriver, fb: FloatArray, fbv: FloatArray, iq: FloatArray,
                 following_error: tuple[float, ...], following_max: list[float],
                 following_sq: list[float]) -> None:
        super().__init__(driver, fb, fbv, iq)
        self.limits = tuple(following_error)
        self.following_max, self.following_sq = following_max, following_sq

    def check(self, now: float, sp: list[float]) -> None:
        """Check the feedback at ``now`` [s, clock] and the following error against the
        setpoint ``sp`` [joint units].

        Raises
        ------
        SafetyFault
            Stale feedback, a drive error, a non-finite value or a following error.
        """
        fb = self.fresh(now)
        fmax, fsq = self.following_max, self.following_sq
        bad = -1
        for j, limit in enumerate(self.limits):
            e = abs(sp[j] - fb[j])
            if e > fmax[j]:
                fmax[j] = e
            fsq[j] += e * e
            if e > limit and bad < 0:
                bad, err = j, e
        if bad >= 0:
            name = self.driver.names[bad]
            raise SafetyFault(f"following error of {name}: {err:.4g} exceeds "
                              f"{self.limits[bad]:.4g} (joint units)", "following error",
                              (name,))


class LimitCheck:
    """Check a setpoint before it is sent; keep what the statics predicted for it.

    Parameters
    ----------
    names : sequence of str
        The motors, in setpoint order.
    ranges : ndarray, shape (3, 2)
        Allowed joint range per motor [joint units].
    predictor : StaticsPredictor
    safety : SafetyLimits

    Attributes
    ----------
    t_min, t_max, l_min : float
        Predicted smallest and largest tension [N] and smallest tendon length [m] of
        the last setpoint that reached the statics check (also of one it refused).
    """

    def __init__(self, names: tuple[str, ...], ranges: FloatArray,
                 predictor: StaticsPredictor, safety: SafetyLimits) -> None:
        self.names = names
        self.ranges = tuple((float(lo), float(hi)) for lo, hi in ranges)
        self.predictor, self.safety = predictor, safety
        # The limits, read once (SafetyLimits is frozen).
        self._tension_window = safety.tension_window
        self._min_length = safety.min_length_m
        self.t_min = self.t_max = self.l_min = math.nan
        self._prediction: Prediction | None = None  # of the last check
        self._palm: tuple[tuple[float, ...], tuple[float, ...]] = (
            (math.nan,) * 3, (math.nan,) * 4)

    @property
    def palm_pred(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The predicted palm position [m] and quaternion (w-x-y-z) of the last setpoint
        that reached the statics check (NaN before any), computed when first asked:
        most ticks never ask (only a recording or a tracking error does)."""
        if self._prediction is not None:
            self._palm = self.predictor.palm_of(self._prediction)
            self._prediction = None
        return self._palm

    def check(self, m: list[float], mv: list[float], sp: FloatArray) -> None:
        """Check the setpoint ``m`` (the same values as the array ``sp``) [joint units]
        and its velocity ``mv`` [joint units/s].

        Raises
        ------
        SafetyFault
            A non-finite value, a motor outside its range, a predicted tension outside
            the window or a tendon shorter than the minimum.
        """
        if not all_finite(m, mv):
            raise SafetyFault(f"non-finite setpoint {m}")
        for j, (lo, hi) in enumerate(self.ranges):
            if not lo <= m[j] <= hi:
                raise SafetyFault(f"{self.names[j]} setpoint {m[j]:.6g} outside "
                                  f"[{lo:.6g}, {hi:.6g}]")
        (self.t_min, self.t_max, self.l_min,
         self._prediction) = self.predictor.check_limits(sp)
        t_lo, t_hi = self._tension_window
        if self.t_min < t_lo or self.t_max > t_hi:
            T = self.predictor.evaluate(sp)[0]
            raise SafetyFault(f"predicted tendon tensions {np.round(T, 3).tolist()} N outside "
                              f"[{t_lo}, {t_hi}] N")
        if self.l_min < self._min_length:
            raise SafetyFault(f"predicted tendon length {self.l_min * 1e3:.3f} mm below "
                              f"{self._min_length * 1e3:.3f} mm")
