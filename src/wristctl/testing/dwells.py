"""Dwell sets computed from a known mechanism instead of measured.

For judging a planned calibration sweep before running it (what can it identify, how
well under a given measurement noise), for the calibration tests and for
``tools/bench_calibration.py``; wristctl's own commands never use it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from wristctl.calibration.dwells import Dwells
from wristctl.config.wrist import WristConfig, mounted
from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics import WristModel
from wristctl.statics.rotations import quaternion_multiply


def synthetic_dwells(config: WristConfig, motors: NDArray[np.float64], *,
                     noise_deg: float = 0.0, noise_mm: float = 0.0, seed: int = 0,
                     source: str = "synthetic",
                     load: tuple[float, tuple[float, float, float]] | None = None,
                     gravity_m_s2: Sequence[float] | None = None) -> Dwells:
    """The dwells a pose measurement of the mechanism ``config`` would give.

    For judging a planned sweep before running it (what can it identify, how well
    under a given measurement noise), for tests and for benchmarks.

    Parameters
    ----------
    config : WristConfig
        The "true" mechanism.
    motors : ndarray, shape (n, n_motors)
        Joint coordinates of the dwells [rad, rad, m].
    noise_deg, noise_mm : float
        Standard deviation of Gaussian measurement noise per axis: a small rotation
        [deg] and a position offset [mm].
    seed : int
        For the noise.
    source : str
        Name of the data set.
    load : (mass [kg], point [m] in the palm frame), optional
        A mass hung on the palm while measuring.
    gravity_m_s2 : sequence of 3 floats, optional
        The mount while measuring; the configuration's when None.
    """
    as_mounted = mounted(config, gravity_m_s2=gravity_m_s2, load=load,
                         label="synthetic mount")
    model = WristModel.from_wrist_config(as_mounted)
    amap = ActuationMap.from_config(config)
    rng = np.random.default_rng(seed)
    motors = np.asarray(motors, dtype=float)
    pos, quat, state = [], [], None
    for m in motors:
        state = model.equilibrium(amap.rest_lengths_from_motors(m), start=state)
        pos.append(state.palm_position + rng.normal(0.0, noise_mm * 1e-3, 3))
        half = np.radians(rng.normal(0.0, noise_deg, 3)) / 2.0
        dq = np.array([1.0, *half]) / math.sqrt(1.0 + float(half @ half))
        quat.append(quaternion_multiply(dq, state.palm_quaternion))
    n = len(motors)
    return Dwells(source, np.asarray(as_mounted.gravity_m_s2, dtype=float), load, motors,
                  np.array(pos), np.array(quat), np.zeros((n, 2)),
                  np.zeros(n, dtype=int), np.zeros((n, motors.shape[1])))
