"""Validated, frozen configuration of the wrist mechanism and its drives.

:class:`Where` (a location in a configuration document, for messages),
:func:`load_yaml` and :func:`merge_overlay` are the validation layer every
``load_*``/``parse_*`` function of the project shares.
"""

from wristctl.config._schema import Where, load_yaml, merge_overlay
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
    "Where",
    "WristConfig",
    "default_config_dir",
    "default_config_file",
    "load_wrist_config",
    "load_yaml",
    "merge_overlay",
]
