"""The paper's three prototype-against-simulation observations on the `prototype` preset.

Each scene runs end to end (controller → CAN → virtual drives → prototype plant →
noisy motion capture) on the preset and on the nominal plant; the observation must
appear on the first and not on the second (the model predicts the rig exactly
there, so a metric that fires on both would be measuring the metric).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wristctl import observations as ob
from wristctl.recordings import read_telemetry
from wristctl.session import run_scene
from wristctl.sim.presets import split_plant, virtual_sim_config


def record(scene: str, tmp: Path, plant: tuple[str, ...]) -> ob.Traces:
    wrist, sims = split_plant(plant)
    d = tmp / f"{scene}-{'-'.join(plant) or 'nominal'}"
    run_scene(scene, record_dir=d, plant=wrist, sim=virtual_sim_config(sims),
              handle_signals=False)
    model, actuation = ob.model_for_recording(d)
    return ob.traces(read_telemetry(d / "telemetry.csv"), model, actuation)


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], ob.Traces]:
    tmp = tmp_path_factory.mktemp("prototype-scenes")
    return {(scene, label): record(scene, tmp, plant)
            for scene in ("stiffen", "wave", "square")
            for label, plant in (("prototype", ("prototype",)), ("nominal", ()))}


def test_stiffening_steps_fall_short_by_a_growing_amount(runs: dict) -> None:
    proto = ob.stiffen_shortfall(runs["stiffen", "prototype"], n_steps=4)
    nominal = ob.stiffen_shortfall(runs["stiffen", "nominal"], n_steps=4)
    assert np.all(proto.measured_steps_mm > 0.0)
    assert np.all(proto.measured_steps_mm < proto.model_steps_mm), proto
    assert np.all(np.diff(proto.gap_mm) > 0.0), proto.gap_mm  # the gap grows
    assert proto.gap_mm[-1] > 0.1
    assert np.max(np.abs(nominal.gap_mm)) < 0.01  # the nominal plant is the model


def test_wave_amplitude_is_smaller_and_lags_at_the_limits(runs: dict) -> None:
    proto = ob.wave_response(runs["wave", "prototype"], axis=1)
    nominal = ob.wave_response(runs["wave", "nominal"], axis=1)
    p2p = np.abs(np.diff(proto.measured_deg)) / np.abs(np.diff(proto.commanded_deg))
    p2p_nominal = np.abs(np.diff(nominal.measured_deg)) / np.abs(np.diff(nominal.commanded_deg))
    assert np.all(p2p < 0.99), p2p
    assert np.all(np.abs(p2p_nominal - 1.0) < 0.005), p2p_nominal
    # Retarded where the motion reverses: later than the nominal plant by more than a
    # motion-capture period (1/60 s) at every limit.
    period = 1.0 / 60.0
    assert np.median(proto.limit_lag_s) > np.median(nominal.limit_lag_s) + period
    assert np.all(proto.limit_lag_s >= nominal.limit_lag_s)


def test_square_plateaus_are_tilted(runs: dict) -> None:
    proto = ob.plateau_tilt(runs["square", "prototype"])
    nominal = ob.plateau_tilt(runs["square", "nominal"])
    assert len(proto) >= 2 and len(proto) == len(nominal)
    assert np.max(proto) > 0.001 and np.max(proto) > 20.0 * max(np.max(nominal), 1e-5)


def test_model_prediction_is_the_nominal_plant_and_not_the_prototype(runs: dict) -> None:
    """`wristctl plot`'s dotted curve: the model at the measured motors.  At rest on the
    nominal plant it is what motion capture sees; on the prototype it is not."""
    nominal, proto = runs["square", "nominal"], runs["square", "prototype"]
    at_rest = nominal.dwell
    assert np.max(np.abs(nominal.model_deg[at_rest] - nominal.meas_deg[at_rest])) < 1e-3
    gap = np.abs(proto.model_deg[proto.dwell] - proto.meas_deg[proto.dwell])
    assert np.max(gap) > 0.1
