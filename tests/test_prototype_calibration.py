"""Calibration against the virtual prototype: repeatability over noise seeds.

The fit's reported 1σ must agree with the spread of its estimates over five seeds
of measurement noise.  On the nominal plant (the model's own family, noise the only
error) the pooled χ² must lie in its 99 % interval: σ is right.  On the prototype,
the residual has a systematic part the seeds do not change, so σ must be at least
the spread (χ² at or below the interval: conservative, never over-confident).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from wristctl.calibration.hysteresis import BandSearch, friction_band
from wristctl.calibration.settings import load_calibration_settings, load_zero_settings
from wristctl.calibration.sweep import sweep_waypoints
from wristctl.calibration.zero import ZeroResult, zero_session
from wristctl.config.motors import load_motors_config
from wristctl.config.wrist import load_wrist_config
from wristctl.errors import CalibrationError
from wristctl.sim.config import load_sim_config
from wristctl.sim.plant import WristPlant
from wristctl.sim.presets import resolve_plant, split_plant, virtual_sim_config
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


def _play_signal(slope: float, centre: float, below: float, above: float):
    """A capstan whose palm sticks within [x − below, x + above] (a play operator):
    the signal is ``slope · (palm − centre)``."""
    palm = [0.0]

    def at(x: float) -> float:
        palm[0] = min(max(palm[0], x - below), x + above)
        return slope * (palm[0] - centre)

    return at


@pytest.mark.parametrize("slope", [0.28, -0.4])
def test_band_search_takes_the_middle_of_the_two_crossings(slope: float) -> None:
    centre, below, above, step = 0.0123, 0.004, 0.003, 0.005
    signal = _play_signal(slope, centre, below, above)
    x = 0.02
    search = BandSearch(slope, step, signal(x))
    for _ in range(20):
        if search.done:
            break
        x = search.next(x, signal(x))
    assert search.done
    # On the sliding branches the crossings are exact: centre + below moving up,
    # centre − above moving down.
    assert search.crossings[1] == pytest.approx(centre + below, abs=1e-12)
    assert search.crossings[-1] == pytest.approx(centre - above, abs=1e-12)
    assert search.width_rad == pytest.approx(below + above, abs=1e-12)
    assert search.centre_rad == pytest.approx(centre + 0.5 * (below - above), abs=1e-12)
    assert "friction band" in search.report("M1", "tilt", "rad", 0.035)
    with pytest.raises(CalibrationError, match=r"max_friction_band_rad = 0\.005"):
        search.report("M1", "tilt", "rad", 0.005)


def test_band_search_refuses_a_zero_slope() -> None:
    with pytest.raises(ValueError, match="slope must be non-zero"):
        BandSearch(0.0, 0.005, 1e-3)


def _home_seed(tmp_path: Path, name: str, friction: bool) -> ZeroResult:
    (tmp_path / f"{name}.yaml").write_text(yaml.safe_dump({
        "rig": {"scatter": {"seed": 3}, **({} if friction else {"friction": {"coefficient": 0.0}})},
        "sensors": {"seed": 3}, "mocap": {"seed": 3}}), encoding="utf-8")
    wrist, sim = split_plant(["prototype", str(tmp_path / f"{name}.yaml")])
    return zero_session(plant=wrist, sim=virtual_sim_config(list(sim), None),
                        record_dir=tmp_path / name)


def test_homing_on_the_prototype_centres_on_the_friction_band(tmp_path: Path) -> None:
    """Scatter seed 3: the default tolerance lies inside the friction band, so the
    secant cannot centre; homing measures the band and takes its middle, which lands
    where the same rig without friction centres."""
    sticky = _home_seed(tmp_path, "sticky", friction=True)
    clean = _home_seed(tmp_path, "clean", friction=False)
    limit = load_zero_settings().max_friction_band_rad
    doc = json.loads((tmp_path / "sticky" / "zero.json").read_text("utf-8"))
    for n, c in sticky.centres.items():
        band = c.friction_band_rad
        assert band is not None and 0.0 < band < limit, (n, band)
        assert doc["centres"][n]["friction_band_rad"] == pytest.approx(band, rel=1e-12)
        # A quarter of the band: the band's asymmetry (e^{μφ} − 1 against 1 − e^{−μφ})
        # and the encoder's 0.77 mrad count are what separate the two.
        assert abs(sticky.offsets[n] - clean.offsets[n]) < 0.25 * band, n
        clean_band = clean.centres[n].friction_band_rad
        assert clean_band is None or clean_band < 0.5 * band, (n, clean_band)
