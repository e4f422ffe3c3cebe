"""The simulated motion capture: :class:`MocapStream` observes the virtual plant.

It is a :class:`~wristctl.pose.PoseSource`; the sample type, the interface and the
CSV files live in :mod:`wristctl.pose` (re-exported here).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.pose import (
    CSV_COLUMNS,
    CsvPoseSource,
    PoseSample,
    PoseSource,
    write_pose_csv,
)
from wristctl.pose import unit_quaternion as _normalised
from wristctl.statics.rotations import (
    matrix_from_quaternion,
    matrix_from_rotation_vector,
    quaternion_from_matrix,
)

__all__ = ["CSV_COLUMNS", "CsvPoseSource", "MocapStream", "PoseSample", "PoseSource",
           "write_pose_csv"]

FloatArray = NDArray[np.float64]


class MocapStream:
    """A simulated motion-capture system observing the plant.

    The virtual wrist calls :meth:`capture` at every sample time (``rate_hz``) with the
    true palm pose; the stream adds seeded Gaussian noise (position per axis;
    orientation as a small random rotation applied in the world frame) and makes the
    sample available ``latency_s`` later.  Safe to read from another thread.

    Parameters
    ----------
    rate_hz : float
        Sample rate [Hz] (60 like the paper's system).
    latency_s : float
        Capture → available [s].
    position_noise_std_m, orientation_noise_std_rad : float
        Noise standard deviations (0 = exact).
    seed : int
        Seed of the noise generator: the same seed gives the same noise.
    maxlen : int
        Samples kept (the oldest are dropped).
    clock_now : callable, optional
        Current time for ``latest()`` / ``samples()`` without an explicit time.
    """

    def __init__(self, rate_hz: float = 60.0, latency_s: float = 0.0,
                 position_noise_std_m: float = 0.0, orientation_noise_std_rad: float = 0.0,
                 seed: int = 0, maxlen: int = 100_000,
                 clock_now: Callable[[], float] | None = None) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError(f"rate_hz must be finite and > 0 Hz, got {rate_hz}")
        if not latency_s >= 0.0:
            raise ValueError(f"latency_s must be >= 0 s, got {latency_s}")
        if not (position_noise_std_m >= 0.0 and orientation_noise_std_rad >= 0.0):
            raise ValueError("noise standard deviations must be >= 0")
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz
        self.latency_s = float(latency_s)
        self.position_noise_std_m = float(position_noise_std_m)
        self.orientation_noise_std_rad = float(orientation_noise_std_rad)
        self._rng = np.random.default_rng(seed)
        self._samples: deque[PoseSample] = deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self._clock_now = clock_now
        self.captured = 0

    def capture(self, t: float, position_m: ArrayLike, quaternion_wxyz: ArrayLike) -> PoseSample:
        """Record the true pose at capture time ``t`` [s]; return the (noisy) sample."""
        p = np.asarray(position_m, dtype=float)
        q = np.asarray(quaternion_wxyz, dtype=float)
        if self.position_noise_std_m > 0.0:
            p = p + self._rng.normal(0.0, self.position_noise_std_m, 3)  # (a new array)
        if self.orientation_noise_std_rad > 0.0:
            R = matrix_from_rotation_vector(
                self._rng.normal(0.0, self.orientation_noise_std_rad, 3))
            q = quaternion_from_matrix(R @ matrix_from_quaternion(q))
        x, y, z = p.tolist()
        sample = PoseSample(float(t), (x, y, z), _normalised(q))
        with self._lock:
            self._samples.append(sample)
            self.captured += 1
        return sample

    def next_capture_time(self, after: float) -> float:
        """The first sample time at or after ``after`` [s] (multiples of the period)."""
        k = math.ceil(after * self.rate_hz - 1e-9)
        return k * self.period_s

    def _now(self, t: float | None) -> float:
        if t is not None:
            return float(t)
        if self._clock_now is None:
            raise ValueError("this stream has no clock: pass the time t explicitly")
        return float(self._clock_now())

    def latest(self, t: float | None = None) -> PoseSample | None:
        """The newest sample with ``capture time + latency ≤ t``."""
        horizon = self._now(t) - self.latency_s + 1e-12
        samples = self._samples
        if samples:
            # Samples are kept in capture order, and a reader polls at least as often
            # as they become available: the newest one is nearly always the answer.
            # (Reading the last item of a deque is atomic; the loop below needs the
            # lock against a capture in another thread.)
            newest = samples[-1]
            if newest.t <= horizon:
                return newest
        with self._lock:
            for s in reversed(samples):
                if s.t <= horizon:
                    return s
        return None

    def samples(self, since: float, until: float | None = None) -> list[PoseSample]:
        """Available samples captured in ``(since, until − latency]``."""
        horizon = self._now(until) - self.latency_s
        with self._lock:
            return [s for s in self._samples if since < s.t <= horizon + 1e-12]
