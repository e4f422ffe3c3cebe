"""motors.yaml / mit_models.yaml loader: defaults, and errors that name file and key."""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.canbus.odrive import ControlMode, InputMode
from wristctl.config import Where
from wristctl.config.motors import (
    load_mit_models,
    load_motors_config,
    parse_motors_config,
)
from wristctl.errors import ConfigError
from wristctl.paths import default_config_file

BASE: dict[str, Any] = yaml.safe_load(default_config_file("motors.yaml").read_text())
MODELS = load_mit_models()


def parse(doc: dict[str, Any]):
    return parse_motors_config(doc, Where("test.yaml"), MODELS)


def edited(**motor_changes: Any) -> dict[str, Any]:
    doc = copy.deepcopy(BASE)
    doc["motors"][0].update(motor_changes)
    return doc


def test_defaults():
    cfg = load_motors_config()
    assert cfg.names == ("M1", "M2", "M3")
    assert [m.node_id for m in cfg.motors] == [1, 2, 3]
    assert [m.transmission for m in cfg.motors] == ["capstan", "capstan", "screw"]
    assert cfg.bitrate_bit_s == 1_000_000
    assert cfg.max_bus_load == 0.8
    assert (cfg.control_mode, cfg.input_mode) == (ControlMode.POSITION_CONTROL,
                                                  InputMode.PASSTHROUGH)
    m1, _, m3 = cfg.motors
    # +-170 deg: derived from the default wrist.yaml's workspace (motors.yaml comment)
    assert m1.position_max == pytest.approx(math.radians(170))
    assert m1.turns_per_joint_unit == pytest.approx(1 / (2 * math.pi))
    assert m3.lead_m_per_rev == 0.002
    assert m3.turns_per_joint_unit == pytest.approx(500.0)
    assert (m3.position_min, m3.position_max) == (-0.010, 0.013)
    assert all(m.feedback_timeout_s == 0.1 for m in cfg.motors)
    assert m1.cyclic_rates_hz["heartbeat"] == 10.0


def test_file_errors_name_the_file_and_key(tmp_path: Path):
    p = tmp_path / "motors.yaml"
    doc = edited(sign=0)
    p.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError) as err:
        load_motors_config(p)
    assert err.value.source == str(p)
    assert err.value.key == "motors[0].sign"
    assert "+1 or -1" in err.value.problem


def test_yaml_exponent_without_sign_is_a_string_and_is_rejected(tmp_path: Path):
    p = tmp_path / "motors.yaml"
    text = default_config_file("motors.yaml").read_text().replace(
        "bitrate_bit_s: 1000000", "bitrate_bit_s: 1.0e6")
    p.write_text(text)
    with pytest.raises(ConfigError, match=r"bus.bitrate_bit_s: expected an integer, got str"):
        load_motors_config(p)


@pytest.mark.parametrize(
    ("changes", "key", "message"),
    [
        ({"protocol": "canopen"}, "motors[0].protocol", "choose one of"),
        ({"transmission": "belt"}, "motors[0].transmission", "choose one of"),
        ({"node_id": 64}, "motors[0].node_id", "<= 63"),
        ({"gear_ratio": -2.0}, "motors[0].gear_ratio", "> 0"),
        ({"position_limits_rad": [1.0, -1.0]}, "motors[0].position_limits_rad", "min < max"),
        ({"velocity_limit_rad_s": 0.0}, "motors[0].velocity_limit_rad_s", "> 0"),
        ({"feedback_timeout_s": "0.1"}, "motors[0].feedback_timeout_s", "expected a number"),
        ({"lead_m_per_rev": 0.002}, "motors[0].lead_m_per_rev", "unknown key"),
        ({"cyclic_rates_hz": {"encoder_estimates": 0.0}},
         "motors[0].cyclic_rates_hz.encoder_estimates", "> 0 Hz"),
        ({"cyclic_rates_hz": {"temperature": 1.0}}, "motors[0].cyclic_rates_hz.temperature",
         "unknown key"),
        ({"cyclic_rates_hz": {"heartbeat": 4.0, "encoder_estimates": 200.0},
          "watchdog_timeout_s": 0.2}, "motors[0].watchdog_timeout_s",
         "expires before the heartbeat that confirms closed loop"),
    ],
)
def test_motor_errors(changes, key, message):
    with pytest.raises(ConfigError) as err:
        parse(edited(**changes))
    assert err.value.key == key
    assert message in err.value.problem


def test_missing_key_is_named():
    doc = copy.deepcopy(BASE)
    del doc["motors"][2]["lead_m_per_rev"]
    msg = r"motors\[2\]: missing required key\(s\) \['lead_m_per_rev'\]"
    with pytest.raises(ConfigError, match=msg):
        parse(doc)


def test_duplicate_names_and_node_ids_are_rejected():
    doc = copy.deepcopy(BASE)
    doc["motors"][1]["name"] = "M1"
    with pytest.raises(ConfigError, match="repeated: \\['M1'\\]"):
        parse(doc)
    doc = copy.deepcopy(BASE)
    doc["motors"][1]["node_id"] = 1
    with pytest.raises(ConfigError, match="also used by M1"):
        parse(doc)


def test_only_position_control_is_supported():
    doc = copy.deepcopy(BASE)
    doc["enable"]["control_mode"] = "VELOCITY_CONTROL"
    with pytest.raises(ConfigError, match=r"enable.control_mode: .*POSITION_CONTROL"):
        parse(doc)


def mit_motor(**changes: Any) -> dict[str, Any]:
    m = {
        "name": "M4", "protocol": "mit", "node_id": 4, "host_id": 0x7F0, "model": "DM4310",
        "transmission": "capstan", "gear_ratio": 1.0, "sign": -1,
        "position_limits_rad": [-1.0, 1.0], "velocity_limit_rad_s": 10.0,
        "kp_Nm_per_rad": 20.0, "kd_Nm_s_per_rad": 0.5, "feedback_timeout_s": 0.05,
    }
    m.update(changes)
    return m


def test_mit_motor_is_validated_against_its_model():
    doc = copy.deepcopy(BASE)
    doc["motors"].append(mit_motor())
    m4 = parse(doc).motor("M4")
    assert m4.mit_model is MODELS["DM4310"]
    assert (m4.host_id, m4.kp_Nm_per_rad, m4.kd_Nm_s_per_rad) == (0x7F0, 20.0, 0.5)
    for changes, match in (
        ({"model": "AK10-9"}, "choose one of"),
        ({"kp_Nm_per_rad": 600.0}, "<= 500"),
        ({"position_limits_rad": [-13.0, 1.0]}, "beyond the DM4310 range"),
        ({"velocity_limit_rad_s": 31.0}, "beyond the DM4310 range"),
        ({"host_id": 4}, "must differ"),
        ({"host_id": 0x21}, "arbitration id of M1"),
        ({"node_id": 0x22}, "also used by M1"),
    ):
        bad = copy.deepcopy(BASE)
        bad["motors"].append(mit_motor(**changes))
        with pytest.raises(ConfigError, match=match):
            parse(bad)


def test_mit_models_file_errors(tmp_path: Path):
    p = tmp_path / "mit.yaml"
    p.write_text("models:\n  X:\n    p_max_rad: 12.5\n")
    with pytest.raises(ConfigError, match=r"models.X: missing required key"):
        load_mit_models(p)
    p.write_text(default_config_file("mit_models.yaml").read_text().replace(
        "reply_layout: damiao", "reply_layout: tmotor"))
    with pytest.raises(ConfigError, match=r"models.DM4310.reply_layout: 'tmotor' is not allowed"):
        load_mit_models(p)


@settings(max_examples=50)
@given(st.floats(-1e3, 1e3, allow_nan=False), st.floats(1e-3, 1e3, allow_nan=False))
def test_any_valid_limits_load_and_any_inverted_ones_fail(lo, width):
    assert parse(edited(position_limits_rad=[lo, lo + width])).motors[0].position_max == lo + width
    with pytest.raises(ConfigError):
        parse(edited(position_limits_rad=[lo + width, lo]))
