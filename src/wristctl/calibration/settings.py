"""Homing settings: the ``zero:`` section of ``config/calibration.yaml``, validated once.

:func:`load_zero_settings` reads it into a frozen :class:`ZeroSettings`; the homing
(:mod:`wristctl.calibration.zero`) and the model's landmarks
(:mod:`wristctl.calibration.landmarks`) read it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wristctl.config._schema import Where, as_float, as_int, as_mapping, load_yaml
from wristctl.config.paths import default_config_file

PathLike = str | Path

_POSITIVE_FLOATS = (
    "step_rad", "step_m", "backoff_margin_m", "settle_s", "average_s", "rate_hz",
    "speed_rad_s", "speed_m_s", "max_travel_rad", "max_travel_m", "max_current_A",
    "take_up_current_A", "balance_tolerance_A", "tilt_tolerance_rad",
    "torque_constant_Nm_per_A",
)
_KEYS = (*_POSITIVE_FLOATS, "hold_s", "max_centring_steps")


@dataclass(frozen=True)
class ZeroSettings:
    """The ``zero:`` section of ``calibration.yaml`` (SI units; see the file's comments).

    Attributes
    ----------
    step_rad : float
        Capstans: the smallest move [rad] over which the measured slope replaces the
        model's in the secant (and the model's finite-difference step).
    step_m : float
        M3: advance step of the take-up search [m].
    backoff_margin_m : float
        M3: how far past the predicted take-up point to back off, and the back-off
        step when still above the threshold there [m].
    settle_s, average_s : float
        Wait after each move, then the averaging window of Iq and pose [s].
    rate_hz : float
        Setpoint stream rate [Hz].
    speed_rad_s, speed_m_s : float
        Ramp speed of every capstan [rad/s] and screw [m/s] move.
    max_travel_rad, max_travel_m : float
        Search window either side of each motor's start position [rad, m].
    max_current_A : float
        Any |Iq| above this aborts [A].
    take_up_current_A : float
        M3 |Iq| threshold of the take-up landmark [A].
    balance_tolerance_A, tilt_tolerance_rad : float
        Capstan centring tolerance on |Iq| [A] or, with a pose source, on tilt [rad].
    torque_constant_Nm_per_A : float
        The drives' Kt, to predict the model's Iq [N·m/A].
    hold_s : float
        Controlled stop: hold the last setpoints this long before disabling [s].
    max_centring_steps : int
        Moves the capstan search may take.
    source : str
        The file the settings came from.
    """

    step_rad: float
    step_m: float
    backoff_margin_m: float
    settle_s: float
    average_s: float
    rate_hz: float
    speed_rad_s: float
    speed_m_s: float
    max_travel_rad: float
    max_travel_m: float
    max_current_A: float
    take_up_current_A: float
    balance_tolerance_A: float
    tilt_tolerance_rad: float
    torque_constant_Nm_per_A: float
    hold_s: float
    max_centring_steps: int
    source: str

    def travel(self, kind: str) -> float:
        """Search window half-width for a motor kind (``capstan`` [rad] or ``screw`` [m])."""
        return self.max_travel_rad if kind == "capstan" else self.max_travel_m

    def speed(self, kind: str) -> float:
        """Ramp speed for a motor kind [rad/s or m/s]."""
        return self.speed_rad_s if kind == "capstan" else self.speed_m_s


def load_zero_settings(path: PathLike | None = None) -> ZeroSettings:
    """Load the ``zero:`` section of ``calibration.yaml`` (built-in when None).

    Parameters
    ----------
    path : str or Path, optional
        A calibration settings file; its other top-level sections are not read.

    Raises
    ------
    ConfigError
        Naming the file and the key: a missing or unknown key, a non-number, a value
        that must be > 0, or a take-up threshold not below ``max_current_A``.
    """
    data, where = load_yaml(default_config_file("calibration.yaml") if path is None else path)
    return parse_zero_settings(data, where)


def parse_zero_settings(data: Any, where: Where) -> ZeroSettings:
    """Validate the ``zero:`` section of a parsed ``calibration.yaml`` document."""
    top = as_mapping(data, where, required=("zero",), open_keys=True)
    zw = where.key("zero")
    spec = as_mapping(top["zero"], zw, required=_KEYS)
    values: dict[str, Any] = {k: as_float(spec[k], zw.key(k), positive=True)
                              for k in _POSITIVE_FLOATS}
    values["hold_s"] = as_float(spec["hold_s"], zw.key("hold_s"), nonnegative=True)
    values["max_centring_steps"] = as_int(spec["max_centring_steps"],
                                          zw.key("max_centring_steps"), low=1)
    if values["take_up_current_A"] >= values["max_current_A"]:
        raise zw.key("take_up_current_A").error(
            f"must be below max_current_A = {values['max_current_A']} A, got "
            f"{values['take_up_current_A']} A")
    return ZeroSettings(**values, source=where.source)
