"""Parameters of the virtual wrist (``config/sim.yaml``) as validated, frozen data.

Every violation raises :class:`~wristctl.errors.ConfigError` naming the file, the key
and what is allowed.  An overlay in the same schema (``load_sim_config(overlays=…)``)
changes only the keys it names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from wristctl.config._schema import (
    Where,
    as_bool,
    as_float,
    as_int,
    as_list,
    as_mapping,
    as_str,
    load_yaml,
    merge_overlay,
)
from wristctl.paths import default_config_file
from wristctl.sim.prototype import RigSpec, parse_rig
from wristctl.sim.sensors import SensorSpec, parse_sensors

ENCODER_KINDS = ("incremental", "absolute")


@dataclass(frozen=True)
class ODriveModelSpec:
    """Motor and firmware model of a virtual ODrive axis (drive units: rev, N·m, A).

    Attributes
    ----------
    position_bandwidth_rad_s : float
        ``pos_gain`` [(rev/s)/rev = 1/s].
    velocity_bandwidth_rad_s : float
        Bandwidth of the velocity loop; ``vel_gain = ω_v · 2π · J`` [N·m/(rev/s)].
    velocity_integrator_bandwidth_rad_s : float
        ``vel_integrator_gain = ω_i · vel_gain`` [N·m/rev].
    rotor_inertia_kg_m2 : float
        Inertia at the motor [kg·m²].
    torque_constant_Nm_per_A : float
    viscous_friction_Nm_per_rev_s : float
    coulomb_friction_Nm : float
        Decelerates a disarmed rotor to rest.
    velocity_limit_rev_s, current_limit_A : float
        Limits before the host sends Set_Limits.
    overspeed_tolerance : float
        Trip VELOCITY_LIMIT_VIOLATION above ``tolerance · limit`` (0 disables).
    enable_watchdog : bool
        ``axis.config.enable_watchdog`` at power-on (the firmware ships False; a
        client enables it over SDO).
    watchdog_timeout_s : float
        ``axis.config.watchdog_timeout`` at power-on [s]; 0 disables the watchdog.
    encoder : str
        ``"incremental"`` (reads 0 after a reboot) or ``"absolute"``.
    boot_time_s, calibration_time_s : float
    trap_traj_velocity_rev_s, trap_traj_acceleration_rev_s2 : float
        TRAP_TRAJ limits at power-on (deceleration = acceleration).
    max_step_s : float
        Integration sub-step [s].
    bus_voltage_V : float
        DC bus voltage (Get_Bus_Voltage_Current).
    phase_resistance_ohm : float
        Copper loss ``1.5·R·Iq²`` (Get_Powers, bus current, heating).
    ambient_temperature_C, motor_thermal_resistance_K_per_W,
    fet_thermal_resistance_K_per_W, thermal_time_constant_s : float
        First-order heating of motor and inverter by the copper loss (Get_Temperature).
    firmware_version, hardware_version : tuple of 3 int
        What Get_Version reports (hardware 0.0.0: no real board reports it).
    serial_number_base : int
        The drive's 48-bit serial number is this plus its node id (Address).
    """

    position_bandwidth_rad_s: float = 40.0
    velocity_bandwidth_rad_s: float = 300.0
    velocity_integrator_bandwidth_rad_s: float = 30.0
    rotor_inertia_kg_m2: float = 1.0e-4
    torque_constant_Nm_per_A: float = 0.083
    viscous_friction_Nm_per_rev_s: float = 0.0005
    coulomb_friction_Nm: float = 0.02
    velocity_limit_rev_s: float = 20.0
    current_limit_A: float = 10.0
    overspeed_tolerance: float = 1.2
    enable_watchdog: bool = False
    watchdog_timeout_s: float = 0.0
    encoder: str = "incremental"
    boot_time_s: float = 0.5
    calibration_time_s: float = 1.0
    trap_traj_velocity_rev_s: float = 5.0
    trap_traj_acceleration_rev_s2: float = 20.0
    max_step_s: float = 0.0005
    bus_voltage_V: float = 24.0
    phase_resistance_ohm: float = 0.1
    ambient_temperature_C: float = 25.0
    motor_thermal_resistance_K_per_W: float = 2.0
    fet_thermal_resistance_K_per_W: float = 1.0
    thermal_time_constant_s: float = 60.0
    firmware_version: tuple[int, int, int] = (0, 6, 10)
    hardware_version: tuple[int, int, int] = (0, 0, 0)
    serial_number_base: int = 0x57C7_0000_0000

    @property
    def vel_gain(self) -> float:
        """``vel_gain`` [N·m/(rev/s)]."""
        return self.velocity_bandwidth_rad_s * 2.0 * math.pi * self.rotor_inertia_kg_m2

    @property
    def vel_integrator_gain(self) -> float:
        """``vel_integrator_gain`` [N·m/rev]."""
        return self.velocity_integrator_bandwidth_rad_s * self.vel_gain


@dataclass(frozen=True)
class MitModelSpec:
    """Motor model of a virtual MIT-protocol motor (rad, N·m at the output)."""

    rotor_inertia_kg_m2: float = 5.0e-4
    viscous_friction_Nm_per_rad_s: float = 0.001
    timeout_s: float = 0.0
    max_step_s: float = 0.0005


@dataclass(frozen=True)
class PlantSpec:
    """When the plant re-solves its equilibrium.

    Attributes
    ----------
    recompute_threshold_m : float
        Re-solve when a rest length moved more than this since the last solve [m].
    pose_threshold_m : float
        When a pose sample is due, re-solve if a rest length moved more than this [m].
    min_solve_interval_s : float
        Between pose samples, solve at most this often [s] (0: whenever moved).
    """

    recompute_threshold_m: float = 1.0e-6
    pose_threshold_m: float = 1.0e-9
    min_solve_interval_s: float = 0.004


@dataclass(frozen=True)
class MocapSpec:
    """The simulated motion-capture stream."""

    rate_hz: float = 60.0
    latency_s: float = 0.0
    position_noise_std_m: float = 0.0
    orientation_noise_std_rad: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class SimConfig:
    """All virtual-wrist parameters.  Build with :func:`load_sim_config`.

    ``rig`` (frame compliance, friction, scatter: :mod:`wristctl.sim.prototype`) and
    ``sensors`` (encoder counts, Iq noise: :mod:`wristctl.sim.sensors`) are the
    virtual prototype's physics; both are off unless configured.
    """

    source: str
    odrive: ODriveModelSpec
    mit: MitModelSpec
    plant: PlantSpec
    mocap: MocapSpec
    rig: RigSpec = field(default_factory=RigSpec)
    sensors: SensorSpec = field(default_factory=SensorSpec)


def load_sim_config(
    path: str | Path | None = None, overlays: tuple[str | Path, ...] = ()
) -> SimConfig:
    """Load and validate ``sim.yaml`` (the built-in one when ``path`` is None).

    Parameters
    ----------
    path : str or Path, optional
    overlays : tuple of str or Path
        Files in the same schema applied on top, in order.

    Raises
    ------
    ConfigError
        Naming the file, the key and what is allowed.
    """
    data, where = load_yaml(default_config_file("sim.yaml") if path is None else path)
    sources = [where.source]
    for overlay in overlays:
        odata, owhere = load_yaml(overlay)
        data = merge_overlay(data, odata, owhere)
        sources.append(owhere.source)
    return parse_sim_config(data, Where(" + ".join(sources)))


def _floats(spec: Any, w: Where, rules: dict[str, dict[str, Any]]) -> dict[str, Any]:
    doc = as_mapping(spec, w, required=tuple(rules))
    return {k: as_float(doc[k], w.key(k), **kw) for k, kw in rules.items()}


_ODRIVE_NON_FLOAT = ("encoder", "enable_watchdog", "firmware_version", "hardware_version",
                     "serial_number_base")


def _version(value: Any, w: Where) -> tuple[int, int, int]:
    items = as_list(value, w, min_items=3)
    if len(items) != 3:
        raise w.error(f"expected [major, minor, revision], got {len(items)} items")
    major, minor, rev = (as_int(x, w.key(i), low=0, high=255) for i, x in enumerate(items))
    return (major, minor, rev)


_POS = {"positive": True}
_NONNEG = {"nonnegative": True}


def parse_sim_config(data: Any, where: Where) -> SimConfig:
    """Validate a parsed ``sim.yaml`` document (see :func:`load_sim_config`)."""
    top = as_mapping(data, where, required=("odrive", "mit", "plant", "mocap"),
                     optional=("rig", "sensors"))
    ow = where.key("odrive")
    odoc = as_mapping(top["odrive"], ow, open_keys=True)
    missing = [k for k in _ODRIVE_NON_FLOAT if k not in odoc]
    if missing:
        raise ow.error(f"missing required key(s) {missing}")
    encoder = as_str(odoc["encoder"], ow.key("encoder"), choices=ENCODER_KINDS)
    versions = {k: _version(odoc[k], ow.key(k)) for k in ("firmware_version", "hardware_version")}
    extra = dict(
        encoder=encoder,
        enable_watchdog=as_bool(odoc["enable_watchdog"], ow.key("enable_watchdog")),
        serial_number_base=as_int(odoc["serial_number_base"], ow.key("serial_number_base"),
                                  low=0, high=(1 << 48) - 64),
        **versions,
    )
    orules = {
        "position_bandwidth_rad_s": _POS,
        "velocity_bandwidth_rad_s": _POS,
        "velocity_integrator_bandwidth_rad_s": _NONNEG,
        "rotor_inertia_kg_m2": _POS,
        "torque_constant_Nm_per_A": _POS,
        "viscous_friction_Nm_per_rev_s": _NONNEG,
        "coulomb_friction_Nm": _NONNEG,
        "velocity_limit_rev_s": _POS,
        "current_limit_A": _POS,
        "overspeed_tolerance": {"nonnegative": True, "high": 100.0},
        "watchdog_timeout_s": {"nonnegative": True, "high": 60.0},
        "boot_time_s": {"nonnegative": True, "high": 60.0},
        "calibration_time_s": {"nonnegative": True, "high": 600.0},
        "trap_traj_velocity_rev_s": _POS,
        "trap_traj_acceleration_rev_s2": _POS,
        "max_step_s": {"positive": True, "low": 1e-6, "high": 0.01},
        "bus_voltage_V": {"positive": True, "high": 1000.0},
        "phase_resistance_ohm": _NONNEG,
        "ambient_temperature_C": {"low": -50.0, "high": 100.0},
        "motor_thermal_resistance_K_per_W": _NONNEG,
        "fet_thermal_resistance_K_per_W": _NONNEG,
        "thermal_time_constant_s": _POS,
    }
    rest = {k: v for k, v in odoc.items() if k not in _ODRIVE_NON_FLOAT}
    ovals = _floats(rest, ow, orules)
    if 0.0 < ovals["overspeed_tolerance"] < 1.0:
        raise ow.key("overspeed_tolerance").error(
            f"must be 0 (off) or >= 1 (a fraction of the limit would trip in normal motion), "
            f"got {ovals['overspeed_tolerance']}"
        )
    odrive = ODriveModelSpec(**extra, **ovals)
    # Semi-implicit Euler on the velocity loop is stable only for ω_v·h < 2; keep a margin.
    if odrive.velocity_bandwidth_rad_s * odrive.max_step_s > 0.5:
        raise ow.key("max_step_s").error(
            f"velocity_bandwidth_rad_s * max_step_s must be <= 0.5 for a stable integration, "
            f"got {odrive.velocity_bandwidth_rad_s * odrive.max_step_s:.3g}"
        )
    mit = MitModelSpec(**_floats(top["mit"], where.key("mit"), {
        "rotor_inertia_kg_m2": _POS,
        "viscous_friction_Nm_per_rad_s": _NONNEG,
        "timeout_s": {"nonnegative": True, "high": 60.0},
        "max_step_s": {"positive": True, "low": 1e-6, "high": 0.01},
    }))
    plant = PlantSpec(**_floats(top["plant"], where.key("plant"), {
        "recompute_threshold_m": {"nonnegative": True, "high": 1e-3},
        "pose_threshold_m": {"nonnegative": True, "high": 1e-3},
        "min_solve_interval_s": {"nonnegative": True, "high": 0.1},
    }))
    if plant.pose_threshold_m > plant.recompute_threshold_m:
        raise where.key("plant").key("pose_threshold_m").error(
            f"must be <= recompute_threshold_m ({plant.recompute_threshold_m}), "
            f"got {plant.pose_threshold_m}"
        )
    mw = where.key("mocap")
    mdoc = as_mapping(top["mocap"], mw, required=("rate_hz", "latency_s", "position_noise_std_m",
                                                  "orientation_noise_std_rad", "seed"))
    mocap = MocapSpec(
        rate_hz=as_float(mdoc["rate_hz"], mw.key("rate_hz"), positive=True, high=10_000.0),
        latency_s=as_float(mdoc["latency_s"], mw.key("latency_s"), nonnegative=True, high=10.0),
        position_noise_std_m=as_float(mdoc["position_noise_std_m"],
                                      mw.key("position_noise_std_m"), nonnegative=True,
                                      high=0.01),
        orientation_noise_std_rad=as_float(mdoc["orientation_noise_std_rad"],
                                           mw.key("orientation_noise_std_rad"),
                                           nonnegative=True, high=0.1),
        seed=as_int(mdoc["seed"], mw.key("seed"), low=0),
    )
    rig = parse_rig(top.get("rig", {}), where.key("rig"))
    sensors = parse_sensors(top.get("sensors", {}), where.key("sensors"))
    return SimConfig(source=where.source, odrive=odrive, mit=mit, plant=plant, mocap=mocap,
                     rig=rig, sensors=sensors)
