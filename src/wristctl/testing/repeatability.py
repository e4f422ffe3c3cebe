"""Repeatability of ``calibrate fit``: does the reported 1σ match the spread over noise?

:func:`plant_dwells` makes the dwells a sweep would give on any virtual-wrist plant
(the nominal :class:`~wristctl.sim.plant.WristPlant` or the virtual prototype's
:class:`~wristctl.sim.prototype.PrototypePlant`, whose friction remembers the path),
with seeded motion-capture noise of a dwell mean.  :func:`seed_coverage` fits the
same plant under several noise seeds and compares the estimates' spread with the
standard uncertainties the fit reported, parameter by parameter and pooled:

    χ² = Σ_params Σ_seeds ((x_s − x̄) / σ_s)²,   dof = n_params · (n_seeds − 1).

With white noise as the only error, χ²/dof ≈ 1.  When the plant has physics the model
lacks, the residual (and so σ) carries a systematic part that does not change with
the seed: χ²/dof ≪ 1, the reported σ is conservative for repeatability but says
nothing about the bias, which only a residual budget shows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import stats

from wristctl.calibration.dwells import Dwells
from wristctl.calibration.fit import FitOptions, fit
from wristctl.config.wrist import WristConfig
from wristctl.sim.plant import WristPlant
from wristctl.statics.rotations import quaternion_multiply

FloatArray = NDArray[np.float64]


def dwell_noise(position_std_m: float, orientation_std_rad: float, rate_hz: float,
                averaged_s: float) -> tuple[float, float]:
    """Noise of a dwell mean from per-sample motion-capture noise.

    Returns
    -------
    noise_mm, noise_deg : float
        Standard deviation per axis of the mean of ``rate_hz · averaged_s`` samples.
    """
    n = max(1, int(rate_hz * averaged_s))
    return position_std_m * 1e3 / math.sqrt(n), math.degrees(orientation_std_rad) / math.sqrt(n)


def plant_dwells(plant: WristPlant, motors: FloatArray, *, noise_mm: float, noise_deg: float,
                 seed: int, source: str = "plant") -> Dwells:
    """The dwells a sweep over ``motors`` (in order) gives on ``plant``.

    Parameters
    ----------
    plant : WristPlant
        Moved through the grid in order (friction state carries over).
    motors : ndarray, shape (n, 3)
        Joint coordinates of the dwells [rad, rad, m].
    noise_mm, noise_deg : float
        Standard deviation of the measured dwell mean, per axis [mm], [deg].
    seed : int
    source : str
    """
    rng = np.random.default_rng(seed)
    motors = np.asarray(motors, dtype=float)
    pos, quat = [], []
    for m in motors:
        plant.update(m, force=True)
        pos.append(plant.palm_position + rng.normal(0.0, noise_mm * 1e-3, 3))
        half = np.radians(rng.normal(0.0, noise_deg, 3)) / 2.0
        dq = np.array([1.0, *half]) / math.sqrt(1.0 + float(half @ half))
        quat.append(quaternion_multiply(dq, plant.palm_quaternion))
    n = len(motors)
    gravity = np.asarray(plant.model.config.gravity_m_s2, dtype=float)
    return Dwells(source, gravity, None, motors, np.array(pos), np.array(quat),
                  np.zeros((n, 2)), np.zeros(n, dtype=int), np.zeros((n, motors.shape[1])))


@dataclass(frozen=True)
class Coverage:
    """Estimates over noise seeds against their reported uncertainties.

    Attributes
    ----------
    names : list of str
    values : ndarray, shape (n_seeds, n_params)
        Estimates [SI].
    stds : ndarray, shape (n_seeds, n_params)
        Reported standard uncertainties [SI].
    spread : ndarray, shape (n_params,)
        Sample standard deviation of the estimates over seeds [SI].
    chi2, dof : float
        Pooled statistic (module docstring) and its degrees of freedom.
    interval : (float, float)
        The central 99 % interval of χ²(dof).
    residual_rms_deg : float
        Mean orientation residual after the fit [deg] (model error plus noise).
    """

    names: list[str]
    values: FloatArray
    stds: FloatArray
    spread: FloatArray
    chi2: float
    dof: float
    interval: tuple[float, float]
    residual_rms_deg: float

    @property
    def ratio(self) -> FloatArray:
        """Spread over the median reported σ, per parameter (≈ 1 when σ is right)."""
        return self.spread / np.median(self.stds, axis=0)


def seed_coverage(make_plant: object, base: WristConfig, motors: FloatArray, *,
                  noise_mm: float, noise_deg: float, seeds: Sequence[int],
                  names: Sequence[str], options: FitOptions | None = None) -> Coverage:
    """Fit a fresh plant's dwells under each noise seed (see module docstring).

    Parameters
    ----------
    make_plant : callable
        ``make_plant() -> WristPlant``: a new plant per seed (same physics and path).
    base : WristConfig
        The model the fit starts from.
    motors : ndarray, shape (n, 3)
    noise_mm, noise_deg : float
        Dwell-mean noise (see :func:`dwell_noise`).
    seeds : sequence of int
    names : sequence of str
        Parameters to fit; every one must be identified under every seed.

    Raises
    ------
    ValueError
        A parameter was held (not identified) under some seed.
    """
    values, stds, rms = [], [], []
    for seed in seeds:
        dwells = plant_dwells(make_plant(), motors, noise_mm=noise_mm,  # type: ignore[operator]
                              noise_deg=noise_deg, seed=seed, source=f"seed {seed}")
        result = fit([dwells], base, options=options or FitOptions(min_dwells=8), names=names)
        got = {p.name: p for p in result.identified}
        missing = [n for n in names if n not in got or got[n].std is None]
        if missing:
            raise ValueError(f"seed {seed}: {missing} not identified")
        values.append([got[n].value for n in names])
        stds.append([got[n].std for n in names])
        rms.append(result.after.orientation_rms_deg)
    v, s = np.array(values), np.array(stds)
    chi2 = float(np.sum(((v - v.mean(axis=0)) / s) ** 2))
    dof = float(v.shape[1] * (v.shape[0] - 1))
    interval = (float(stats.chi2.ppf(0.005, dof)), float(stats.chi2.ppf(0.995, dof)))
    return Coverage(list(names), v, s, v.std(axis=0, ddof=1), chi2, dof, interval,
                    float(np.mean(rms)))
