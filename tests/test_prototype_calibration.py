"""Calibration against the virtual prototype: repeatability over noise seeds.

The fit's reported 1σ must agree with the spread of its estimates over five seeds
of measurement noise.  On the nominal plant (the model's own family, noise the only
error) the pooled χ² must lie in its 99 % interval: σ is right.  On the prototype,
the residual has a systematic part the seeds do not change, so σ must be at least
the spread (χ² at or below the interval: conservative, never over-confident).
"""

from __future__ import annotations

import numpy as np
import pytest

from wristctl.calibration.hysteresis import friction_band
from wristctl.calibration.settings import load_calibration_settings
from wristctl.calibration.sweep import sweep_waypoints
from wristctl.config.motors import load_motors_config
from wristctl.config.wrist import load_wrist_config
from wristctl.sim.config import load_sim_config
from wristctl.sim.plant import WristPlant
from wristctl.sim.presets import resolve_plant
from wristctl.sim.prototype import FrictionSpec, RigSpec, build_plant
from wristctl.statics import WristModel
from wristctl.testing.repeatability import dwell_noise, plant_dwells, seed_coverage

SEEDS = (1, 2, 3, 4, 5)
NAMES = ("M1.gain", "M2.gain", "M3.gain", "M1.zero_offset", "M2.zero_offset",
         "M3.zero_offset")


@pytest.fixture(scope="module")
def grid() -> np.ndarray:
    model = WristModel.from_config()
    points, _levels = sweep_waypoints(model, load_motors_config(),
                                      load_calibration_settings().sweep)
    return np.array(points)


@pytest.fixture(scope="module")
def noise() -> tuple[float, float]:
    """The prototype's motion capture, averaged over half of a 1 s sweep dwell.
    Ten times the quoted 0.01 mm, so that noise, not the solver, sets the spread."""
    m = load_sim_config(None, (resolve_plant("prototype"),)).mocap
    return dwell_noise(10 * m.position_noise_std_m, 10 * m.orientation_noise_std_rad,
                       m.rate_hz, 0.5)


def test_plant_dwells_of_the_nominal_plant_are_the_model() -> None:
    model = WristModel.from_config()
    d = plant_dwells(WristPlant(model), np.array([[0.1, -0.2, 0.001]]), noise_mm=0.0,
                     noise_deg=0.0, seed=0)
    eq = model.equilibrium(WristPlant(model).actuation.rest_lengths_from_motors(
        [0.1, -0.2, 0.001]))
    assert np.allclose(d.position_m[0], eq.palm_position, atol=1e-9)


def test_reported_sigma_covers_the_seed_spread_on_the_nominal_plant(
        grid: np.ndarray, noise: tuple[float, float]) -> None:
    model = WristModel.from_config()
    cov = seed_coverage(lambda: WristPlant(model), load_wrist_config(), grid,
                        noise_mm=noise[0], noise_deg=noise[1], seeds=SEEDS, names=NAMES)
    lo, hi = cov.interval
    assert lo <= cov.chi2 <= hi, (cov.chi2, cov.dof, cov.ratio)


def test_reported_sigma_is_conservative_on_the_prototype(
        grid: np.ndarray, noise: tuple[float, float]) -> None:
    sim = load_sim_config(None, (resolve_plant("prototype"),))
    model = WristModel.from_config()
    cov = seed_coverage(lambda: build_plant(model, sim.rig), load_wrist_config(), grid,
                        noise_mm=noise[0], noise_deg=noise[1], seeds=SEEDS, names=NAMES)
    assert cov.chi2 <= cov.interval[1], (cov.chi2, cov.dof, cov.ratio)
    # The seeds do move the estimates: the test measures a spread, not a constant.
    assert np.all(cov.spread > 0.0)


def test_friction_band_is_found_where_friction_is_and_not_elsewhere(grid: np.ndarray) -> None:
    model = WristModel.from_config()
    config = load_wrist_config()
    sticky = plant_dwells(build_plant(model, RigSpec(friction=FrictionSpec(0.15, 1.5708, 3.0))),
                          grid, noise_mm=0.0, noise_deg=0.002, seed=1)
    clean = plant_dwells(WristPlant(model), grid, noise_mm=0.0, noise_deg=0.002, seed=1)
    for band in friction_band(sticky, config):
        assert band.half_width_deg > 5.0 * band.half_width_std_deg, band
        assert band.explained > 0.5, band
    for band in friction_band(clean, config):
        assert abs(band.half_width_deg) < 4.0 * band.half_width_std_deg, band
        assert band.explained < 0.2, band
