"""controller.yaml: errors name the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from wristctl.control.settings import load_controller_settings
from wristctl.errors import ConfigError


def test_controller_settings_errors_name_the_key(tmp_path) -> None:
    bad = tmp_path / "controller.yaml"
    good = load_controller_settings().source
    text = Path(good).read_text().replace("rate_hz: 500.0", "rate_hz: -5.0")
    bad.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_controller_settings(bad)
    assert info.value.key == "loop.rate_hz"
    assert "must be > 0" in info.value.problem
