"""Validated, frozen configuration of the wrist mechanism and its drives."""

from wristctl.config.wrist import (
    BodySpec,
    ElementSpec,
    LimitsSpec,
    NodeSpec,
    SolverSpec,
    TransmissionSpec,
    WristConfig,
    load_wrist_config,
)
from wristctl.paths import default_config_dir, default_config_file

__all__ = [
    "BodySpec",
    "ElementSpec",
    "LimitsSpec",
    "NodeSpec",
    "SolverSpec",
    "TransmissionSpec",
    "WristConfig",
    "default_config_dir",
    "default_config_file",
    "load_wrist_config",
]
