"""The virtual prototype's physics, each effect on its own (wristctl.sim.prototype, sensors)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from wristctl.canbus.odrive import feedback
from wristctl.config import Where
from wristctl.errors import ConfigError
from wristctl.sim.config import load_sim_config
from wristctl.sim.plant import WristPlant
from wristctl.sim.prototype import (
    ComplianceSpec,
    FrictionSpec,
    PrototypePlant,
    RigSpec,
    ScatterSpec,
    build_plant,
    parse_rig,
    scattered_config,
)
from wristctl.sim.sensors import SensorLayer, SensorSpec, quantise_turns
from wristctl.statics import WristModel


@pytest.fixture(scope="module")
def model() -> WristModel:
    return WristModel.from_config()


def tilt_x_deg(plant: WristPlant) -> float:
    q = plant.palm_quaternion
    return float(np.degrees(2.0 * np.arcsin(q[1])))


def cycle(plant: WristPlant, amplitude_rad: float = 0.5, n: int = 21) -> np.ndarray:
    """M1 0 → +A → −A → +A; rows (θ1 [rad], tilt about x [deg], branch ±1)."""
    rows = []
    legs = [(0.0, amplitude_rad, 1), (amplitude_rad, -amplitude_rad, -1),
            (-amplitude_rad, amplitude_rad, 1)]
    for a, b, sign in legs:
        for th in np.linspace(a, b, n)[1:]:
            plant.update([th, 0.0, 0.0])
            rows.append((th, tilt_x_deg(plant), sign))
    return np.array(rows)


def loop_area(rows: np.ndarray) -> float:
    """Area between the falling and the rising branch of the full loop [deg·rad] (> 0 when
    the output lags its input: the rising branch lies below the falling one)."""
    n = (len(rows)) // 3
    down = rows[n:2 * n]
    up = rows[2 * n:]
    grid = np.linspace(-0.4, 0.4, 41)
    d = np.interp(grid, down[::-1, 0], down[::-1, 1])
    u = np.interp(grid, up[:, 0], up[:, 1])
    return float(np.sum(d - u) * (grid[1] - grid[0]))


# ---------------------------------------------------------------- zero = today's plant
def test_zero_coefficients_are_todays_plant_exactly(model: WristModel) -> None:
    assert type(build_plant(model, RigSpec())) is WristPlant
    ref = WristPlant(model)
    proto = PrototypePlant(model, RigSpec(FrictionSpec(0.0, 1.5, 2.0)))
    for joint in ([0.2, -0.1, 0.001], [-0.3, 0.25, 0.004], [0.0, 0.0, 0.0]):
        ref.update(joint)
        proto.update(joint)
        assert np.array_equal(ref.palm_position, proto.palm_position)
        assert np.array_equal(ref.tendon_tensions, proto.tendon_tensions)
        assert np.array_equal(ref.joint_efforts(), proto.joint_efforts())


def test_builtin_sim_yaml_has_every_effect_off() -> None:
    sim = load_sim_config()
    assert not sim.rig.active and not sim.sensors.active


# ---------------------------------------------------------------- frame compliance
def test_frame_deflection_grows_monotonically_with_tension(model: WristModel) -> None:
    plant = PrototypePlant(model, RigSpec(ComplianceSpec(0.2, 0.05)))
    tensions = np.linspace(0.0, 20.0, 11)
    d = np.array([plant.frame_deflection([t, 0.0, 0.0, 0.0])[0] for t in tensions])
    assert d[0] == 0.0 and np.all(np.diff(d) > 0.0)
    # The shared frame lengthens the unloaded tendons too.
    assert plant.frame_deflection([10.0, 0.0, 0.0, 0.0])[2] > 0.0


def test_compliance_shortens_travel_monotonically(model: WristModel) -> None:
    """A stiffening step of M3 moves the palm less the more compliant the frame."""
    steps = []
    for f in (0.0, 0.1, 0.3, 0.6):
        plant = build_plant(model, RigSpec(ComplianceSpec(f, f / 4)))
        z0 = plant.palm_position[2]
        plant.update([0.0, 0.0, 0.0021])
        steps.append(z0 - plant.palm_position[2])
        eff = getattr(plant, "effective_rest_lengths", None)
        if f:  # the solved rest lengths carry the deflection of the solved tensions
            assert eff == pytest.approx(plant.rest_lengths
                                        + plant.frame_deflection(plant.tendon_tensions),
                                        abs=1e-8)
    assert steps[0] > 0.0 and np.all(np.diff(steps) < 0.0), steps


# ---------------------------------------------------------------- friction
def test_friction_gives_a_lagging_hysteresis_loop(model: WristModel) -> None:
    free = cycle(WristPlant(model))
    assert abs(loop_area(free)) < 1e-9
    areas = []
    for mu in (0.05, 0.1, 0.2):
        rows = cycle(PrototypePlant(model, RigSpec(friction=FrictionSpec(mu, 1.5, 2.0))))
        areas.append(loop_area(rows))
        # Amplitude smaller than the friction-free plant's at the turning points.
        assert np.max(rows[:, 1]) < np.max(free[:, 1])
    assert areas[0] > 0.0 and np.all(np.diff(areas) > 0.0), areas


def test_friction_band_follows_the_capstan_equation(model: WristModel) -> None:
    mu, phi, ratio = 0.2, 1.5, 2.0
    plant = PrototypePlant(model, RigSpec(friction=FrictionSpec(mu, phi, ratio)))
    k = np.array([e.stiffness_N_per_m for e in model.config.elements if e.kind == "tendon"])
    lo, hi = plant.friction_band(np.full(4, 0.03), np.full(4, 5.0))
    assert hi - 0.03 == pytest.approx(5.0 * (np.exp(mu * phi) - 1.0) / (ratio * k))
    assert 0.03 - lo == pytest.approx(5.0 * (1.0 - np.exp(-mu * phi)) / (ratio * k))
    # Capstan-side tensions stay within the capstan equation's ratio of the palm side.
    plant.update([0.3, 0.0, 0.0])
    ratio_t = plant.capstan_tensions / plant.tendon_tensions
    assert np.all(ratio_t <= np.exp(mu * phi) + 1e-6)
    assert np.all(ratio_t >= np.exp(-mu * phi) - 1e-6)
    assert np.any(np.abs(ratio_t - 1.0) > 1e-3)  # some tendon is at the edge of slipping


# ---------------------------------------------------------------- scatter
def test_scatter_is_seeded_and_has_the_configured_spread(model: WristModel) -> None:
    spec = ScatterSpec(0.1, 0.05, 2e-4, seed=3)
    a = scattered_config(model.config, spec)
    b = scattered_config(model.config, spec)
    c = scattered_config(model.config, ScatterSpec(0.1, 0.05, 2e-4, seed=4))
    assert scattered_config(model.config, ScatterSpec()) is model.config

    def ks(cfg: object, kind: str) -> np.ndarray:
        return np.array([e.stiffness_N_per_m for e in cfg.elements if e.kind == kind])

    assert np.array_equal(ks(a, "spring"), ks(b, "spring"))
    assert not np.array_equal(ks(a, "spring"), ks(c, "spring"))
    rel = np.concatenate([ks(cfg, "spring") / ks(model.config, "spring") - 1.0
                          for cfg in (scattered_config(model.config, ScatterSpec(0.1, 0, 0, s))
                                      for s in range(20))])
    assert np.std(rel) == pytest.approx(0.1, rel=0.15)
    def pos(cfg: object, name: str) -> np.ndarray:
        return np.array(next(n.position_m for n in cfg.nodes if n.name == name))

    moved = np.array([pos(a, n) - pos(model.config, n) for n in ("N1", "N2", "N5", "N8")])
    assert np.all(np.abs(moved) > 0.0) and np.all(np.abs(moved) < 5 * 2e-4)
    carpal = pos(a, "N9") - pos(model.config, "N9")
    assert np.all(carpal == 0.0)


def test_transmission_scatter_moves_gains_and_zeros(model: WristModel) -> None:
    spec = ScatterSpec(gain_fraction=0.03, capstan_zero_std_rad=0.035, screw_zero_std_m=3e-4,
                       seed=1)
    corr = scattered_config(model.config, spec).raw["transmission"]["corrections"]
    assert all(abs(c["gain"] - 1.0) > 0.0 for c in corr.values())
    assert 0.0 < abs(corr["M3"]["zero_offset_m"]) < 5 * 3e-4
    plant = build_plant(model, RigSpec(scatter=spec))
    nominal = WristPlant(model)
    # At the controller's zero the prototype is not at the neutral pose.
    assert abs(tilt_x_deg(plant)) > 0.01 and abs(tilt_x_deg(nominal)) < 1e-9


# ---------------------------------------------------------------- sensors
def test_encoder_quantisation_step_is_the_resolution() -> None:
    cpr = 8192
    layer = SensorLayer(SensorSpec(encoder_counts_per_rev=cpr), [1])
    rng = np.random.default_rng(0)
    true = rng.uniform(-3.0, 3.0, 500)
    got = np.array([feedback.decode_encoder_estimates(layer.apply(
        feedback.encode_encoder_estimates(1, float(x), 0.5))).position_rev for x in true])
    counts = got * cpr
    assert np.allclose(counts, np.round(counts), atol=1e-3)
    assert np.max(np.abs(got - true)) <= 0.5 / cpr + 1e-6
    assert np.min(np.diff(np.unique(np.round(counts)))) == 1.0
    assert quantise_turns(0.123, 0) == 0.123
    # Other nodes' frames pass untouched.
    other = feedback.encode_encoder_estimates(5, 0.123456, 0.0)
    assert layer.apply(other) is other


def test_iq_noise_has_the_configured_sigma_and_is_seeded() -> None:
    def draw(seed: int) -> np.ndarray:
        layer = SensorLayer(SensorSpec(iq_noise_std_A=0.02, seed=seed), [2])
        return np.array([feedback.decode_iq(layer.apply(feedback.encode_iq(2, 0.3, 0.25)))
                         .iq_measured_A for _ in range(4000)])

    a, b, c = draw(1), draw(1), draw(2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.mean(a) == pytest.approx(0.25, abs=3 * 0.02 / np.sqrt(4000))
    assert np.std(a) == pytest.approx(0.02, rel=0.05)


# ---------------------------------------------------------------- configuration
@pytest.mark.parametrize(("doc", "key"), [
    ({"friction": {"coefficient": -0.1}}, "rig.friction.coefficient"),
    ({"frame_compliance": {"tendon_fraction": 5.0}}, "rig.frame_compliance.tendon_fraction"),
    ({"scatter": {"node_position_std_m": 0.01}}, "rig.scatter.node_position_std_m"),
    ({"friction": {"mu": 0.1}}, "rig.friction"),
])
def test_bad_rig_values_name_the_key(doc: dict, key: str) -> None:
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        parse_rig(doc, Where("test.yaml").key("rig"))


def test_sim_overlay_switches_effects_on(tmp_path: Path) -> None:
    overlay = tmp_path / "rig.yaml"
    overlay.write_text("rig: {friction: {coefficient: 0.1, wrap_angle_rad: 1.0}}\n"
                       "sensors: {encoder_counts_per_rev: 4096}\n", encoding="utf-8")
    sim = load_sim_config(None, (overlay,))
    assert sim.rig.friction.active and not sim.rig.frame_compliance.active
    assert sim.sensors.encoder_counts_per_rev == 4096


# ---------------------------------------------------------------- presets and CLI plumbing
def test_plant_references_resolve_and_split_by_kind(tmp_path: Path) -> None:
    from wristctl.sim.presets import preset_names, resolve_plant, split_plant

    assert {"prototype", "perturbed"} <= set(preset_names())
    wrist, sim = split_plant(["perturbed", "prototype"])
    assert [p.name for p in wrist] == ["perturbed.yaml"]
    assert [p.name for p in sim] == ["prototype.yaml"]
    with pytest.raises(ConfigError, match="not a preset name"):
        resolve_plant("no-such-plant")
    own = tmp_path / "mine.yaml"
    own.write_text("mocap: {latency_s: 0.02}\n", encoding="utf-8")
    assert split_plant([own]) == ((), (own,))


def test_prototype_preset_switches_every_effect_on() -> None:
    from wristctl.sim.presets import resolve_plant

    sim = load_sim_config(None, (resolve_plant("prototype"),))
    rig = sim.rig
    assert rig.frame_compliance.active and rig.friction.active and rig.scatter.active
    assert sim.sensors.active
    assert sim.mocap.position_noise_std_m == pytest.approx(1e-5)  # the paper's 0.01 mm
    assert sim.mocap.latency_s > 0.0


def test_virtual_wrist_runs_the_prototype_plant_behind_its_drives() -> None:
    import can

    from wristctl.sim import VirtualWrist
    from wristctl.sim.presets import resolve_plant

    sim = load_sim_config(None, (resolve_plant("prototype"),))
    with can.Bus(channel="test-prototype-wrist", interface="virtual") as bus:
        wrist = VirtualWrist(bus, sim=sim)
    assert isinstance(wrist.plant, PrototypePlant)
    assert wrist.sensors.spec.encoder_counts_per_rev == 8192
    with can.Bus(channel="test-nominal-wrist", interface="virtual") as bus:
        assert type(VirtualWrist(bus).plant) is WristPlant


def test_cli_refuses_plant_and_sim_on_a_real_bus(capsys: pytest.CaptureFixture) -> None:
    from wristctl.cli import main

    code = main(["run", "square", "--sim", "x.yaml", "--interface", "virtual",
                 "--channel", "c"])
    assert code == 2
    assert "--plant and --sim change the built-in virtual wrist" in capsys.readouterr().err
