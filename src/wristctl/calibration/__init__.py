"""Calibration of the wrist: homing (``calibrate zero``), the sweep and the fit."""

from wristctl.calibration.settings import ZeroSettings, load_zero_settings
from wristctl.calibration.zero import find_zero, homing_motors_config, zero_session
from wristctl.calibration.zero_result import ZeroResult

__all__ = [
    "ZeroResult",
    "ZeroSettings",
    "find_zero",
    "homing_motors_config",
    "load_zero_settings",
    "zero_session",
]
