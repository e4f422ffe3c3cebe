"""Palm poses: the sample, the interface every pose source implements, and the CSV files.

A :class:`PoseSource` yields :class:`PoseSample`\\ s of the palm frame in the forearm
frame (README *Conventions*: metres, unit quaternion ``(w, x, y, z)`` with ``w ≥ 0``).
``t`` is the capture time [s]; a sample becomes *available* ``latency`` later.  The
simulated :class:`~wristctl.sim.pose.MocapStream`, the recorded :class:`CsvPoseSource`
and a real motion-capture client (:class:`~wristctl.pose_stream.UdpPoseSource`)
implement the same two methods.  Neither the controller nor the calibration needs the
simulator for them.

CSV format (the calibration reads it): a header ``t,px,py,pz,qw,qx,qy,qz`` then one
row per sample, SI units, forearm frame, capture times strictly increasing.
"""

from __future__ import annotations

import bisect
import csv
import math
import threading
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, TextIO, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike

from wristctl.errors import ConfigError
from wristctl.statics.rotations import USER_QUATERNION_NORM_TOLERANCE

CSV_COLUMNS = ("t", "px", "py", "pz", "qw", "qx", "qy", "qz")


@dataclass(frozen=True)
class PoseSample:
    """One palm pose.

    Attributes
    ----------
    t : float
        Capture time [s].
    position_m : tuple of 3 float
        Palm frame origin in the forearm frame [m].
    quaternion_wxyz : tuple of 4 float
        Palm orientation, unit, scalar first, ``w ≥ 0``.
    """

    t: float
    position_m: tuple[float, float, float]
    quaternion_wxyz: tuple[float, float, float, float]

    def as_row(self) -> tuple[float, ...]:
        """``(t, px, py, pz, qw, qx, qy, qz)``."""
        return (self.t, *self.position_m, *self.quaternion_wxyz)


@runtime_checkable
class PoseSource(Protocol):
    """Anything that delivers palm poses."""

    def latest(self, t: float | None = None) -> PoseSample | None:
        """The newest sample available at time ``t`` [s] (now when None); None if none yet."""
        ...

    def samples(self, since: float, until: float | None = None) -> list[PoseSample]:
        """Samples available at ``until`` (now when None) captured strictly after ``since``.

        A consumer polls with ``since`` = the capture time of the last sample it has.
        """
        ...


class ReceivedPoses:
    """The sample store of a live pose source: a receiving thread appends stamped
    samples, the controller reads them (the :class:`PoseSource` reading methods).

    A base class of the UDP and motion-capture sources: ``_samples`` (oldest first,
    at most ``maxlen``) is appended to under ``_lock``; ``_clock_now`` [s] is the time
    base of the stamps, and "now" for a query without a time.
    """

    def __init__(self, maxlen: int, clock_now: Callable[[], float]) -> None:
        self._samples: deque[PoseSample] = deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self._clock_now = clock_now

    def latest(self, t: float | None = None) -> PoseSample | None:
        """The newest sample stamped at or before ``t`` (now when None)."""
        horizon = self._clock_now() if t is None else float(t)
        with self._lock:
            for s in reversed(self._samples):
                if s.t <= horizon:
                    return s
        return None

    def samples(self, since: float, until: float | None = None) -> list[PoseSample]:
        """Samples stamped in ``(since, until]`` (until now when None)."""
        horizon = self._clock_now() if until is None else float(until)
        with self._lock:
            return [s for s in self._samples if since < s.t <= horizon]


def unit_quaternion(q: ArrayLike) -> tuple[float, float, float, float]:
    """``q`` normalised, scalar first with ``w ≥ 0``, as plain floats."""
    a = np.asarray(q, dtype=float)
    a = a / np.linalg.norm(a)
    if a[0] < 0.0:
        a = -a
    return (float(a[0]), float(a[1]), float(a[2]), float(a[3]))


class CsvPoseSource:
    """Poses recorded in a CSV file (columns ``t, px, py, pz, qw, qx, qy, qz``).

    Parameters
    ----------
    path : str or Path

    Raises
    ------
    ConfigError
        The file is missing, has other columns, a non-numeric or non-finite value,
        a quaternion far from unit norm, or capture times that do not increase.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = str(path)
        try:
            with open(path, newline="", encoding="utf-8") as fh:
                rows = list(csv.reader(fh))
        except OSError as exc:
            raise ConfigError(self.path, "<file>", f"cannot read ({exc.strerror or exc})") from exc
        if not rows or tuple(c.strip() for c in rows[0]) != CSV_COLUMNS:
            got = rows[0] if rows else []
            raise ConfigError(self.path, "header",
                              f"expected columns {list(CSV_COLUMNS)}, got {got}")
        out: list[PoseSample] = []
        for i, row in enumerate(rows[1:], start=2):
            if not row:
                continue
            where = f"line {i}"
            if len(row) != len(CSV_COLUMNS):
                raise ConfigError(self.path, where, f"expected 8 values, got {len(row)}")
            try:
                v = [float(x) for x in row]
            except ValueError as exc:
                raise ConfigError(self.path, where, f"not a number ({exc})") from exc
            if not all(math.isfinite(x) for x in v):
                raise ConfigError(self.path, where, f"values must be finite, got {row}")
            n = math.sqrt(sum(x * x for x in v[4:]))
            if abs(n - 1.0) > USER_QUATERNION_NORM_TOLERANCE:
                raise ConfigError(self.path, where,
                                  f"quaternion (qw, qx, qy, qz) must be unit, got norm {n:.6g} "
                                  f"(allowed |norm - 1| <= {USER_QUATERNION_NORM_TOLERANCE:g}, "
                                  "normalised on reading)")
            if out and not v[0] > out[-1].t:
                raise ConfigError(self.path, where,
                                  f"capture times must increase, got {v[0]} after {out[-1].t}")
            out.append(PoseSample(v[0], (v[1], v[2], v[3]), unit_quaternion(v[4:])))
        self._samples = out
        self._times = [s.t for s in out]

    def __len__(self) -> int:
        return len(self._samples)

    def __iter__(self) -> Iterator[PoseSample]:
        return iter(self._samples)

    def latest(self, t: float | None = None) -> PoseSample | None:
        """The newest sample at or before ``t`` (the last one when None)."""
        if not self._samples:
            return None
        if t is None:
            return self._samples[-1]
        i = bisect.bisect_right(self._times, t)
        return self._samples[i - 1] if i else None

    def samples(self, since: float, until: float | None = None) -> list[PoseSample]:
        """Samples with capture time in ``(since, until]`` (to the end when None)."""
        lo = bisect.bisect_right(self._times, since)
        hi = len(self._times) if until is None else bisect.bisect_right(self._times, until)
        return self._samples[lo:hi]


def write_pose_csv(samples: Iterable[PoseSample], out: TextIO | str | Path) -> int:
    """Write samples in the :class:`CsvPoseSource` format; return the number of rows."""
    if isinstance(out, (str, Path)):
        with open(out, "w", newline="", encoding="utf-8") as fh:
            return write_pose_csv(samples, fh)
    writer = csv.writer(out)
    writer.writerow(CSV_COLUMNS)
    n = 0
    for s in samples:
        writer.writerow([repr(float(x)) for x in s.as_row()])  # numpy 2 reprs name the type
        n += 1
    return n
