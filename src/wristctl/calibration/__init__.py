"""Calibration of the wrist: homing (``calibrate zero``), the sweep and the fit."""

from wristctl.calibration.zero import (
    ZeroResult,
    ZeroSettings,
    find_zero,
    homing_motors_config,
    load_zero_settings,
    zero_session,
)

__all__ = [
    "ZeroResult",
    "ZeroSettings",
    "find_zero",
    "homing_motors_config",
    "load_zero_settings",
    "zero_session",
]
