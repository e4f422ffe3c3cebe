"""What a firmware-style loop on a general-purpose OS asks of the process.

The cyclic executive runs in CPython: a garbage collection can land inside a tick
(tens of milliseconds for a large heap), the scheduler can run other work on its core,
and a page fault can stall it.  These are the usual remedies, each optional:

* :class:`CollectorPause`: collect the young generations before the drives are
  armed, freeze everything alive (``gc.freeze``: the objects built before the run are
  never scanned again) and switch the collector off for the run; collect the young
  generation only at points where a pause does no harm (between segments), timing and
  counting each;
* :func:`set_realtime_priority`: ``SCHED_FIFO`` at a given priority;
* :func:`set_cpu_affinity`: pin the process to a set of CPUs (:func:`parse_cpu_list`
  reads the ``0,2-3`` notation of ``taskset`` and ``isolcpus``);
* :func:`lock_memory`: ``mlockall`` where permitted.

A request the system refuses raises :class:`RealtimeError` naming what to change,
before any drive is enabled; nothing here is silent.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import os
import time
from collections.abc import Callable
from typing import Any

from wristctl.errors import UsageError

#: ``mlockall`` flags (Linux ``<sys/mman.h>``).
_MCL_CURRENT, _MCL_FUTURE = 1, 2


class RealtimeError(UsageError):
    """The system refused a real-time request (priority, affinity, locked memory)."""


def parse_cpu_list(text: str) -> frozenset[int]:
    """CPU numbers from ``taskset``'s list notation, e.g. ``"0,2-3"`` -> {0, 2, 3}.

    Raises
    ------
    ValueError
        Not a comma-separated list of CPU numbers and ranges ``a-b`` with ``a <= b``.
    """
    cpus: set[int] = set()
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        if not lo.isdigit() or (sep and not hi.isdigit()):
            raise ValueError(f"expected CPU numbers and ranges such as 0,2-3, got {text!r}")
        a, b = int(lo), int(hi) if sep else int(lo)
        if a > b:
            raise ValueError(f"CPU range {part!r} runs backwards")
        cpus.update(range(a, b + 1))
    return frozenset(cpus)


def set_cpu_affinity(cpus: frozenset[int]) -> None:
    """Run this process on ``cpus`` only.

    Raises
    ------
    RealtimeError
        A CPU this process may not use (the ones it may are named), or the system
        has no affinity call.
    """
    if not hasattr(os, "sched_setaffinity"):
        raise RealtimeError("--cpu: this system has no CPU affinity call (Linux only)")
    allowed = os.sched_getaffinity(0)
    outside = sorted(set(cpus) - allowed)
    if outside:
        raise RealtimeError(f"--cpu: CPU {', '.join(map(str, outside))} is not available to "
                            f"this process; allowed: {_cpu_text(allowed)}")
    os.sched_setaffinity(0, cpus)


def set_realtime_priority(priority: int) -> None:
    """Schedule this process ``SCHED_FIFO`` at ``priority``.

    Raises
    ------
    RealtimeError
        The priority is outside the system's ``SCHED_FIFO`` range, or the process may
        not raise it (the message says how to permit it).
    """
    if not hasattr(os, "sched_setscheduler"):
        raise RealtimeError("--rt-priority: this system has no SCHED_FIFO (Linux only)")
    lo, hi = os.sched_get_priority_min(os.SCHED_FIFO), os.sched_get_priority_max(os.SCHED_FIFO)
    if not lo <= priority <= hi:
        raise RealtimeError(f"--rt-priority must be in {lo}..{hi} (SCHED_FIFO), got {priority}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError as exc:
        raise RealtimeError(
            f"--rt-priority {priority}: SCHED_FIFO is not permitted for this user ({exc}); "
            "run as root, give python CAP_SYS_NICE, or allow it with an 'rtprio' line in "
            "/etc/security/limits.conf (and 'ulimit -r')") from exc


def lock_memory() -> str | None:
    """Lock the process's current and future pages in RAM (``mlockall``).

    Returns
    -------
    str or None
        None when locked, else why not (not permitted, or no ``mlockall`` here): locked
        memory is used where permitted, never required.
    """
    name = ctypes.util.find_library("c")
    if name is None:
        return "no C library to call mlockall in"
    libc = ctypes.CDLL(name, use_errno=True)
    if not hasattr(libc, "mlockall"):
        return "this system has no mlockall"
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        return f"mlockall refused: {os.strerror(ctypes.get_errno())} (RLIMIT_MEMLOCK)"
    return None


def _cpu_text(cpus: set[int] | frozenset[int]) -> str:
    return ",".join(map(str, sorted(cpus)))


class CollectorPause:
    """The garbage collector off for a run, collections only where they are safe.

    Use as a context manager around the motion; call :meth:`collect` between segments.
    On entry the young generations are collected and everything alive is frozen (never
    scanned again); on exit the collector is unfrozen and restored to its previous
    state.  The old generation is not collected on entry: with the collector off until
    the exit nothing scans it during the run, and a full collection of a prepared
    scene's heap costs 20-35 ms (a tenth of a simulated run of ``square``) to find, as
    a rule, nothing; what garbage it holds is frozen with it and collected as usual
    once the run has unfrozen it.

    Parameters
    ----------
    clock : callable
        A monotonic clock [s] for timing the collections (``time.perf_counter``).
    """

    def __init__(self, clock: Callable[[], float] = time.perf_counter) -> None:
        self._clock = clock
        self._was_enabled = False
        self.frozen_objects = 0
        self.collections = 0
        self.collected_objects = 0
        self.longest_s = 0.0
        self.total_s = 0.0

    def __enter__(self) -> CollectorPause:
        self._was_enabled = gc.isenabled()
        gc.collect(1)
        gc.freeze()
        self.frozen_objects = gc.get_freeze_count()
        gc.disable()
        return self

    def collect(self) -> float:
        """Collect the young generation now (a point where a pause does no harm).

        Returns
        -------
        float
            How long it took [s].
        """
        t0 = self._clock()
        self.collected_objects += gc.collect(0)
        dt = self._clock() - t0
        self.collections += 1
        self.total_s += dt
        self.longest_s = max(self.longest_s, dt)
        return dt

    def __exit__(self, *exc: object) -> None:
        gc.unfreeze()
        if self._was_enabled:
            gc.enable()

    def summary(self) -> dict[str, Any]:
        """What the pause did, for ``summary.json`` (times in s)."""
        return {"collector": "paused from the enable to the end of the run",
                "frozen_objects": self.frozen_objects, "collections": self.collections,
                "collected_objects": self.collected_objects,
                "collection_total_s": self.total_s, "collection_longest_s": self.longest_s}
