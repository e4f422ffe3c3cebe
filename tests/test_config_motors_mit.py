"""MIT motors in motors.yaml: per-vendor id ranges, replies that must be told apart,
and the zero-frame key of mit_models.yaml."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
import yaml

from wristctl.canbus.mit import ZeroFrame
from wristctl.config import Where
from wristctl.config.motors import load_mit_models, parse_motors_config
from wristctl.errors import ConfigError
from wristctl.paths import default_config_file

BASE: dict[str, Any] = yaml.safe_load(default_config_file("motors.yaml").read_text())
MODELS = load_mit_models()


def mit_motor(name: str = "M4", **changes: Any) -> dict[str, Any]:
    m = {
        "name": name, "protocol": "mit", "node_id": 4, "host_id": 0x70, "model": "AK80-9",
        "transmission": "capstan", "gear_ratio": 1.0, "sign": 1,
        "position_limits_rad": [-1.0, 1.0], "velocity_limit_rad_s": 10.0,
        "kp_Nm_per_rad": 20.0, "kd_Nm_s_per_rad": 0.5, "feedback_timeout_s": 0.05,
    }
    m.update(changes)
    return m


def parse(*motors: dict[str, Any]):
    doc = copy.deepcopy(BASE)
    doc["motors"] = list(motors)  # no ODrive: its ids 0x20..0x7F would collide
    return parse_motors_config(doc, Where("motors.yaml"), MODELS)


@pytest.mark.parametrize("node_id", [0, 5, 127])
def test_cubemars_ids_up_to_127_load(node_id):
    assert parse(mit_motor(node_id=node_id)).motor("M4").node_id == node_id


@pytest.mark.parametrize(("key", "value"), [("node_id", 128), ("node_id", 0x123),
                                            ("host_id", 0x7F0), ("host_id", 128)])
def test_cubemars_ids_beyond_127_are_refused_naming_file_key_and_range(key, value):
    with pytest.raises(ConfigError) as e:
        parse(mit_motor(**{key: value}))
    text = str(e.value)
    assert "motors.yaml" in text and f"motors[0].{key}" in text
    assert "CubeMars (AK80-9)" in text and "ids are 0..127" in text and f"got {value}" in text


@pytest.mark.parametrize(("key", "value"), [("node_id", 0x7FF), ("host_id", 0x7FF)])
def test_damiao_register_id_is_no_motor_or_host_id(key, value):
    with pytest.raises(ConfigError, match=rf"motors\[0\]\.{key}: DAMIAO \(DM4310\) .* ids are "
                                          r"0\.\.2046 \(0x7FE\).*register-frame id"):
        parse(mit_motor(model="DM4310", **{key: value}))


def test_damiao_ids_up_to_0x7fe_load():
    m = parse(mit_motor(model="DM4310", node_id=0x7FE, host_id=0x7F0)).motor("M4")
    assert (m.node_id, m.host_id) == (0x7FE, 0x7F0)


def test_damiao_replies_on_one_host_id_need_distinct_low_nibbles():
    a = mit_motor("M4", model="DM4310", node_id=0x04, host_id=0x7F0)
    ok = mit_motor("M5", model="DM4310", node_id=0x05, host_id=0x7F0)
    assert parse(a, ok).motor("M5").host_id == 0x7F0
    clash = mit_motor("M5", model="DM4310", node_id=0x14, host_id=0x7F0)
    with pytest.raises(ConfigError, match=r"motors\[1\]\.node_id: .*same low 4 bits as M4"):
        parse(a, clash)
    # On different host ids the nibbles may repeat.
    assert parse(a, mit_motor("M5", model="DM4310", node_id=0x14, host_id=0x7F1))


def test_vendors_cannot_share_a_host_id():
    a = mit_motor("M4", model="DM4310", node_id=0x04, host_id=0x70)
    b = mit_motor("M5", model="AK80-9", node_id=0x05, host_id=0x70)
    with pytest.raises(ConfigError, match=r"motors\[1\]\.host_id: .*shared with M4, a damiao"):
        parse(a, b)


def test_zero_frame_key(tmp_path: Path):
    assert MODELS["AK80-9"].zero_frame is ZeroFrame.REST_ONLY
    assert MODELS["DM4310"].zero_frame is ZeroFrame.ANY_MODE
    text = default_config_file("mit_models.yaml").read_text()
    p = tmp_path / "mit.yaml"
    p.write_text(text.replace("zero_frame: any_mode", "zero_frame: never"))
    with pytest.raises(ConfigError, match=r"models.DM4310.zero_frame: 'never' is not allowed"):
        load_mit_models(p)
    p.write_text(text.replace("    zero_frame: rest_only\n", ""))
    assert load_mit_models(p)["AK60-6"].zero_frame is ZeroFrame.REST_ONLY  # vendor default
