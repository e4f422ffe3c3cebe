"""Controller settings (``config/controller.yaml``), validated into frozen dataclasses."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from wristctl.config._schema import Where, as_float, as_int, as_mapping, as_str, load_yaml
from wristctl.paths import default_config_file
from wristctl.trajectory import AxisLimits

MOTORS = ("M1", "M2", "M3")


@dataclass(frozen=True)
class ControllerSettings:
    """Loop rate, trajectory limits and safety thresholds (``docs/running.md``, *The controller*).

    Attributes
    ----------
    rate_hz : float
        Control loop rate [Hz].
    max_consecutive_misses : int
        Missed deadlines in a row that latch a FAULT.
    max_stall_s : float
        A wake-up later than this [s] latches a FAULT (shorter stalls skip the cycles
        they missed; half the drives' watchdog by default).
    spin_s : float
        Busy-wait window of the real-time clock [s].
    enable_timeout_s : float
    synchronization : str
        Ruckig synchronisation (``phase``, ``time`` or ``none``).
    motor_limits : AxisLimits
        Per motor (M1, M2, M3) velocity/acceleration/jerk, joint units.
    task_limits : AxisLimits
        Per task axis (rx, ry [rad], radial stiffness [N/m]).
    stop_limits : AxisLimits
        Deceleration limits of the controlled stop (velocity limits unused).
    following_error : tuple of 3 float
        Fault threshold per motor, joint units.
    hold_s : float
        Hold time at rest before disabling after a stop [s].
    tension_model_radius_m : float
    flush_rows : int
        Telemetry rows waiting that wake the recorder's writer thread early.
    flush_interval_s : float
        The longest time between two writes of the recording [s].
    buffer_rows : int
        Rows the tick may get ahead of the writer before rows are lost.
    source : str
    """

    rate_hz: float
    max_consecutive_misses: int
    max_stall_s: float
    spin_s: float
    enable_timeout_s: float
    synchronization: str
    motor_limits: AxisLimits
    task_limits: AxisLimits
    stop_limits: AxisLimits
    following_error: tuple[float, float, float]
    hold_s: float
    tension_model_radius_m: float
    flush_rows: int
    flush_interval_s: float
    buffer_rows: int
    source: str


def load_controller_settings(path: str | Path | None = None) -> ControllerSettings:
    """Load ``controller.yaml`` (built-in when None).

    Raises
    ------
    ConfigError
        Naming the file, the key and what is allowed.
    """
    data, where = load_yaml(default_config_file("controller.yaml") if path is None else path)
    return parse_controller_settings(data, where)


# Hard ranges of the trajectory limits (velocity, acceleration, jerk) per kind of axis.
# The lower ends keep a move across the whole range (3.5 rad of capstan or tilt, 18 mm of
# screw, 2000 N/m of stiffness) well inside Ruckig's longest trajectory (about 7.6e3 s);
# the upper ones are far beyond what the drives and the mechanism can follow.
LIMIT_RANGES = {
    "rad": ((1e-3, 1e3), (1e-3, 1e5), (1e-2, 1e7)),
    "m": ((1e-5, 1.0), (1e-5, 100.0), (1e-4, 1e4)),
    "N/m": ((1.0, 1e6), (1.0, 1e8), (1.0, 1e10)),
}


def _unit(motor: str) -> str:
    """The joint unit of a motor axis: the screw M3 moves in metres."""
    return "m" if motor == "M3" else "rad"


def _limits(spec: Any, w: Where, unit: str) -> tuple[float, float, float]:
    s = as_mapping(spec, w, required=("max_velocity", "max_acceleration", "max_jerk"))
    return tuple(as_float(s[k], w.key(k), positive=True, low=lo, high=hi)  # type: ignore
                 for k, (lo, hi) in zip(("max_velocity", "max_acceleration", "max_jerk"),
                                        LIMIT_RANGES[unit], strict=True))


def parse_controller_settings(data: Any, where: Where) -> ControllerSettings:
    """Validate a parsed ``controller.yaml`` document."""
    top = as_mapping(data, where, required=("loop", "trajectory", "safety"),
                     optional=("recording",))
    lw = where.key("loop")
    loop = as_mapping(top["loop"], lw, required=("rate_hz",),
                      optional=("max_consecutive_misses", "max_stall_s", "spin_s",
                                "enable_timeout_s"))
    tw = where.key("trajectory")
    traj = as_mapping(top["trajectory"], tw, required=("motors", "task"),
                      optional=("synchronization",))
    mw = tw.key("motors")
    motors = as_mapping(traj["motors"], mw, required=MOTORS)
    m = [_limits(motors[n], mw.key(n), _unit(n)) for n in MOTORS]
    kw = tw.key("task")
    task = as_mapping(traj["task"], kw, required=("tilt", "stiffness"))
    tilt = _limits(task["tilt"], kw.key("tilt"), "rad")
    stiff = _limits(task["stiffness"], kw.key("stiffness"), "N/m")
    sw = where.key("safety")
    safety = as_mapping(top["safety"], sw, required=("following_error", "stop"),
                        optional=("tension_model_radius_m",))
    fw = sw.key("following_error")
    fe = as_mapping(safety["following_error"], fw, required=MOTORS)
    stw = sw.key("stop")
    stop = as_mapping(safety["stop"], stw, required=("max_acceleration", "max_jerk"),
                      optional=("hold_s",))
    sa = as_mapping(stop["max_acceleration"], stw.key("max_acceleration"), required=MOTORS)
    sj = as_mapping(stop["max_jerk"], stw.key("max_jerk"), required=MOTORS)
    rw = where.key("recording")
    rec = as_mapping(top.get("recording", {}), rw, optional=("flush_rows", "flush_interval_s",
                                                                 "buffer_rows"))
    return ControllerSettings(
        rate_hz=as_float(loop["rate_hz"], lw.key("rate_hz"), positive=True, high=10000.0),
        max_consecutive_misses=as_int(loop.get("max_consecutive_misses", 20),
                                      lw.key("max_consecutive_misses"), low=1, high=100_000),
        max_stall_s=as_float(loop.get("max_stall_s", 0.1), lw.key("max_stall_s"),
                             positive=True, high=10.0),
        spin_s=as_float(loop.get("spin_s", 2e-4), lw.key("spin_s"), nonnegative=True,
                        high=0.01),
        enable_timeout_s=as_float(loop.get("enable_timeout_s", 1.0), lw.key("enable_timeout_s"),
                                  positive=True, high=60.0),
        synchronization=as_str(traj.get("synchronization", "phase"), tw.key("synchronization"),
                               choices=("phase", "time", "none")),
        motor_limits=AxisLimits(tuple(x[0] for x in m), tuple(x[1] for x in m),
                                tuple(x[2] for x in m),
                                keys=tuple(f"{where.source}: {mw.key(n).path}" for n in MOTORS)),
        task_limits=AxisLimits((tilt[0], tilt[0], stiff[0]), (tilt[1], tilt[1], stiff[1]),
                               (tilt[2], tilt[2], stiff[2]),
                               keys=tuple(f"{where.source}: {kw.key(k).path}"
                                          for k in ("tilt", "tilt", "stiffness"))),
        stop_limits=AxisLimits(
            tuple(x[0] for x in m),
            tuple(as_float(sa[n], stw.key("max_acceleration").key(n), positive=True,
                           low=LIMIT_RANGES[_unit(n)][1][0], high=LIMIT_RANGES[_unit(n)][1][1])
                  for n in MOTORS),
            tuple(as_float(sj[n], stw.key("max_jerk").key(n), positive=True,
                           low=LIMIT_RANGES[_unit(n)][2][0], high=LIMIT_RANGES[_unit(n)][2][1])
                  for n in MOTORS),
        ),
        following_error=tuple(as_float(fe[n], fw.key(n), positive=True)  # type: ignore[arg-type]
                              for n in MOTORS),
        hold_s=as_float(stop.get("hold_s", 0.2), stw.key("hold_s"), nonnegative=True,
                        high=10.0),
        tension_model_radius_m=as_float(safety.get("tension_model_radius_m", 3e-4),
                                        sw.key("tension_model_radius_m"), positive=True,
                                        high=0.01),
        flush_rows=as_int(rec.get("flush_rows", 2048), rw.key("flush_rows"), low=1,
                          high=1_000_000),
        flush_interval_s=as_float(rec.get("flush_interval_s", 0.5), rw.key("flush_interval_s"),
                                  low=0.01, high=1.0),
        buffer_rows=as_int(rec.get("buffer_rows", 32768), rw.key("buffer_rows"), low=1024,
                           high=10_000_000),
        source=where.source,
    )
