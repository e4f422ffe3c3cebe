"""Injectable clocks: real time for the rig, simulated time for tests and fast runs.

Everything that waits or timestamps in wristctl takes a :class:`Clock`.  On the
:class:`SimClock` nothing sleeps: ``sleep_until`` advances simulated time and runs the
registered *pumps* (the virtual drives, the plant, the pose stream) and scheduled
callbacks in a fixed order, so a run is fast and the same frames come out in the
same order every time.
"""

from __future__ import annotations

import heapq
import itertools
import time
from collections.abc import Callable
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """A source of time [s] that can wait for an absolute deadline.

    Attributes
    ----------
    simulated : bool
        True when time advances only by waiting (work between waits takes none).
    """

    simulated: bool

    def now(self) -> float:
        """Current time [s] (monotonic; the origin is arbitrary)."""
        ...

    def sleep_until(self, deadline: float) -> None:
        """Return at (not before) ``deadline`` [s]; immediately if it has passed."""
        ...


class RealClock:
    """Monotonic wall-clock time; waits by sleeping, then spinning the last stretch.

    ``time.sleep`` overshoots by tens to hundreds of microseconds on a general-purpose
    kernel, so the final ``spin_s`` before a deadline is a busy wait.

    Parameters
    ----------
    spin_s : float
        Busy-wait window before each deadline [s] (default 200 µs).
    """

    def __init__(self, spin_s: float = 200e-6) -> None:
        if not spin_s >= 0.0:
            raise ValueError(f"spin_s must be >= 0 s, got {spin_s}")
        self.spin_s = spin_s
        self.simulated = False

    def now(self) -> float:
        """``time.perf_counter()`` [s]."""
        return time.perf_counter()

    def sleep_until(self, deadline: float) -> None:
        """Sleep until ``deadline - spin_s``, then spin until ``deadline``."""
        remaining = deadline - time.perf_counter()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while time.perf_counter() < deadline:
            pass


class SimClock:
    """Simulated time that advances only when someone waits.

    Pumps (``add_pump``) run every time the clock advances, with the new time, in
    registration order; scheduled callbacks (``call_at``) run at their time, in time
    order and then in scheduling order.  Both may send and receive CAN frames.

    Parameters
    ----------
    start : float
        Initial time [s].
    """

    def __init__(self, start: float = 0.0) -> None:
        self._now = float(start)
        self.simulated = True
        # Replaced, never mutated: a pump that adds or removes one while the pumps run
        # does not change the round in progress.
        self._pumps: tuple[Callable[[float], None], ...] = ()
        self._events: list[tuple[float, int, Callable[[], None]]] = []
        self._seq = itertools.count()
        self._advancing = False

    def now(self) -> float:
        """Current simulated time [s]."""
        return self._now

    def add_pump(self, pump: Callable[[float], None]) -> None:
        """Run ``pump(t)`` whenever the clock advances to ``t``."""
        self._pumps = (*self._pumps, pump)

    def remove_pump(self, pump: Callable[[float], None]) -> None:
        """Stop running ``pump`` (no error if it was not registered)."""
        if pump in self._pumps:
            pumps = list(self._pumps)
            pumps.remove(pump)
            self._pumps = tuple(pumps)

    def call_at(self, when: float, callback: Callable[[], None]) -> None:
        """Run ``callback()`` when the clock reaches ``when`` [s]."""
        heapq.heappush(self._events, (float(when), next(self._seq), callback))

    def sleep_until(self, deadline: float) -> None:
        """Advance to ``deadline``, running due callbacks and the pumps on the way."""
        if self._advancing:
            raise RuntimeError(
                "SimClock.sleep_until called from a pump or callback; a simulated device "
                "must not wait on the clock it is driven by"
            )
        self._advancing = True
        events = self._events
        try:
            while events and events[0][0] <= deadline:
                when, _, callback = heapq.heappop(events)
                self._set(self._now if self._now > when else when)  # = max(when, now)
                callback()
            self._set(self._now if self._now > deadline else deadline)
        finally:
            self._advancing = False

    def advance(self, dt: float) -> None:
        """Advance by ``dt`` [s] (``sleep_until(now + dt)``)."""
        if dt < 0.0:
            raise ValueError(f"cannot advance a clock backwards (dt = {dt} s)")
        self.sleep_until(self._now + dt)

    def _set(self, t: float) -> None:
        self._now = t
        for pump in self._pumps:
            pump(t)

