"""``config/calibration.yaml``: the settings of homing, the sweep and the fit.

Validated once, at load, into frozen dataclasses: :class:`ZeroSettings` (the
``zero:`` section: homing), :class:`SweepSettings` and the fit's options, together
:class:`CalibrationSettings`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wristctl.calibration.fit import FitOptions
from wristctl.config._schema import (
    Where,
    as_bool,
    as_float,
    as_int,
    as_list,
    as_mapping,
    load_yaml,
    merge_overlay,
)
from wristctl.paths import default_config_file
from wristctl.trajectory import AxisLimits

PathLike = str | Path

# ---------------------------------------------------------------------- homing

_ZERO_HIGH = {"settle_s": 60.0, "average_s": 60.0, "rate_hz": 10_000.0, "max_current_A": 100.0,
              "max_travel_rad": 2 * 3.141592653589793, "max_travel_m": 0.05,
              "max_friction_band_rad": 3.141592653589793, "max_stall_s": 10.0,
              "stop_acceleration_rad_s2": 1.0e4, "stop_acceleration_m_s2": 10.0,
              "stop_jerk_rad_s3": 1.0e6, "stop_jerk_m_s3": 1.0e3}
"""Upper bounds of the homing's times, rate, current and travel (docs/configuration.md)."""
_POSITIVE_FLOATS = (
    "step_rad", "step_m", "backoff_margin_m", "settle_s", "average_s", "rate_hz",
    "speed_rad_s", "speed_m_s", "max_travel_rad", "max_travel_m", "max_current_A",
    "take_up_current_A", "balance_tolerance_A", "tilt_tolerance_rad",
    "max_friction_band_rad", "torque_constant_Nm_per_A", "stop_acceleration_rad_s2",
    "stop_acceleration_m_s2", "stop_jerk_rad_s3", "stop_jerk_m_s3", "max_stall_s",
)
_KEYS = (*_POSITIVE_FLOATS, "hold_s", "max_centring_steps", "max_consecutive_misses")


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
    max_friction_band_rad : float
        Where friction keeps the secant from centring within the tolerance, homing
        measures the band (the landmark crossed both ways) and takes its middle; a
        band wider than this [rad of capstan] is an error.
    torque_constant_Nm_per_A : float
        The drives' Kt, to predict the model's Iq [N·m/A].
    stop_acceleration_rad_s2, stop_acceleration_m_s2 : float
        Controlled stop: the brake's acceleration limit of every capstan [rad/s²] and
        screw [m/s²] (the controller's :class:`~wristctl.control.segments.Stop`, with
        the ramp speeds as velocity limits).
    stop_jerk_rad_s3, stop_jerk_m_s3 : float
        The brake's jerk limits [rad/s³, m/s³].
    hold_s : float
        Controlled stop: hold at rest this long after braking, then disable [s].
    max_stall_s : float
        One wake-up later than this is a timing fault [s] (the controller's rule).
    max_consecutive_misses : int
        This many missed cycles in a row is a timing fault.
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
    max_friction_band_rad: float
    torque_constant_Nm_per_A: float
    stop_acceleration_rad_s2: float
    stop_acceleration_m_s2: float
    stop_jerk_rad_s3: float
    stop_jerk_m_s3: float
    max_stall_s: float
    hold_s: float
    max_centring_steps: int
    max_consecutive_misses: int
    source: str

    def travel(self, kind: str) -> float:
        """Search window half-width for a motor kind (``capstan`` [rad] or ``screw`` [m])."""
        return self.max_travel_rad if kind == "capstan" else self.max_travel_m

    def speed(self, kind: str) -> float:
        """Ramp speed for a motor kind [rad/s or m/s]."""
        return self.speed_rad_s if kind == "capstan" else self.speed_m_s

    def stop_limits(self, kinds: Sequence[str]) -> AxisLimits:
        """The controlled stop's brake limits, one axis per motor kind: the ramp speed,
        the stop acceleration and jerk [rad or m per s, s², s³]."""
        capstan = [k == "capstan" for k in kinds]
        return AxisLimits(
            tuple(self.speed(k) for k in kinds),
            tuple(self.stop_acceleration_rad_s2 if c else self.stop_acceleration_m_s2
                  for c in capstan),
            tuple(self.stop_jerk_rad_s3 if c else self.stop_jerk_m_s3 for c in capstan))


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
    values: dict[str, Any] = {k: as_float(spec[k], zw.key(k), positive=True,
                                          high=_ZERO_HIGH.get(k))
                              for k in _POSITIVE_FLOATS}
    values["hold_s"] = as_float(spec["hold_s"], zw.key("hold_s"), nonnegative=True, high=10.0)
    values["max_centring_steps"] = as_int(spec["max_centring_steps"],
                                          zw.key("max_centring_steps"), low=1, high=1000)
    values["max_consecutive_misses"] = as_int(spec["max_consecutive_misses"],
                                              zw.key("max_consecutive_misses"), low=1,
                                              high=1_000_000)
    if values["take_up_current_A"] >= values["max_current_A"]:
        raise zw.key("take_up_current_A").error(
            f"must be below max_current_A = {values['max_current_A']} A, got "
            f"{values['take_up_current_A']} A")
    return ZeroSettings(**values, source=where.source)


# ---------------------------------------------------------------------- sweep, fit

@dataclass(frozen=True)
class SweepSettings:
    """The excitation grid of ``calibrate sweep`` (``sweep:`` in calibration.yaml).

    Attributes
    ----------
    m3_levels_m : tuple of float
        Screw travel of each stiffness level, from the calibrated zero [m].
    capstan_amplitude_rad : float
        Largest capstan angle of the grid, from the calibrated zero [rad].
    grid_points : int
        Grid points per capstan axis (odd).
    tension_margin : float
        In (0, 1]: every grid point keeps tensions within
        ``[T_min / margin, margin · T_max]`` and the remaining tendon length above
        ``min_length / margin`` on the nominal model.
    dwell_s : float
        Hold time per grid point [s].
    settle_fraction : float
        In (0, 1]: the final fraction of a dwell the fit averages.
    """

    m3_levels_m: tuple[float, ...]
    capstan_amplitude_rad: float
    grid_points: int
    tension_margin: float
    dwell_s: float
    settle_fraction: float


@dataclass(frozen=True)
class CalibrationSettings:
    """All of ``calibration.yaml``."""

    source: str
    zero: ZeroSettings
    sweep: SweepSettings
    fit: FitOptions
    min_pose_samples_per_dwell: int
    max_clock_mismatch_s: float


def load_calibration_settings(path: PathLike | None = None,
                              overlays: Sequence[PathLike] = ()) -> CalibrationSettings:
    """Load and check ``calibration.yaml`` (the built-in one when None), with overlays.

    Parameters
    ----------
    path : str or Path, optional
        A whole calibration settings file; the built-in (or ``--config-dir``)
        ``calibration.yaml`` when None.
    overlays : sequence of str or Path
        Partial settings files applied on top, in order (``calibrate --settings``): each
        changes only the keys it names, e.g. ``zero: {tilt_tolerance_rad: 0.002}``, and
        may not name a key the base does not have.  Merged as ``--calibration``
        overlays are merged on ``wrist.yaml``.

    Returns
    -------
    CalibrationSettings
        Its ``source`` names the base and every overlay (``base + overlay``).

    Raises
    ------
    ConfigError
        Naming the file and key: unknown or missing keys, wrong types or signs.
    """
    data, where = load_yaml(default_config_file("calibration.yaml") if path is None else path)
    sources = [where.source]
    for overlay in overlays:
        odata, owhere = load_yaml(overlay)
        if not isinstance(odata, Mapping):
            raise owhere.error("a settings overlay must be a mapping of calibration.yaml "
                               "sections (zero, sweep, fit) to the keys it changes")
        data = merge_overlay(data, odata, owhere)
        sources.append(owhere.source)
    return parse_calibration_settings(data, Where(" + ".join(sources)))


def parse_calibration_settings(data: Any, where: Where) -> CalibrationSettings:
    """Validate a parsed ``calibration.yaml`` document."""
    top = as_mapping(data, where, required=("zero", "sweep", "fit"))
    zero = parse_zero_settings(data, where)
    sw = where.key("sweep")
    s = as_mapping(top["sweep"], sw, required=(
        "m3_levels_m", "capstan_amplitude_rad", "grid_points", "tension_margin", "dwell_s",
        "settle_fraction"))
    levels = tuple(as_float(v, sw.key("m3_levels_m").key(i))
                   for i, v in enumerate(as_list(s["m3_levels_m"], sw.key("m3_levels_m"),
                                                 min_items=1)))
    points = as_int(s["grid_points"], sw.key("grid_points"), low=1, high=101)
    if points % 2 == 0:
        raise sw.key("grid_points").error(
            f"must be odd so that the grid contains the centre, got {points}")
    margin = as_float(s["tension_margin"], sw.key("tension_margin"), positive=True)
    settle = as_float(s["settle_fraction"], sw.key("settle_fraction"), positive=True)
    for key, v in (("tension_margin", margin), ("settle_fraction", settle)):
        if v > 1.0:
            raise sw.key(key).error(f"must be in (0, 1], got {v}")
    sweep = SweepSettings(
        m3_levels_m=levels,
        capstan_amplitude_rad=as_float(s["capstan_amplitude_rad"],
                                       sw.key("capstan_amplitude_rad"), positive=True,
                                       high=3.141592653589793),
        grid_points=points, tension_margin=margin,
        dwell_s=as_float(s["dwell_s"], sw.key("dwell_s"), positive=True, high=600.0),
        settle_fraction=settle,
    )
    fw = where.key("fit")
    f = as_mapping(top["fit"], fw, required=(
        "min_dwells", "min_pose_samples_per_dwell", "max_clock_mismatch_s",
        "orientation_weight_per_deg", "position_weight_per_mm", "identifiability_threshold",
        "max_relative_uncertainty"), optional=("tilt_correction",))
    fit = FitOptions(
        min_dwells=as_int(f["min_dwells"], fw.key("min_dwells"), low=1),
        orientation_weight_per_deg=as_float(f["orientation_weight_per_deg"],
                                            fw.key("orientation_weight_per_deg"), positive=True),
        position_weight_per_mm=as_float(f["position_weight_per_mm"],
                                        fw.key("position_weight_per_mm"), positive=True),
        identifiability_threshold=as_float(f["identifiability_threshold"],
                                           fw.key("identifiability_threshold"), positive=True),
        max_relative_uncertainty=as_float(f["max_relative_uncertainty"],
                                          fw.key("max_relative_uncertainty"), positive=True),
        tilt_correction=as_bool(f.get("tilt_correction", True), fw.key("tilt_correction")),
    )
    return CalibrationSettings(
        source=where.source, zero=zero, sweep=sweep, fit=fit,
        min_pose_samples_per_dwell=as_int(f["min_pose_samples_per_dwell"],
                                          fw.key("min_pose_samples_per_dwell"), low=1),
        max_clock_mismatch_s=as_float(f["max_clock_mismatch_s"], fw.key("max_clock_mismatch_s"),
                                      nonnegative=True),
    )
