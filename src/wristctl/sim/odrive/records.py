"""What a virtual ODrive axis keeps: its configuration (what a reboot restores), its
controller's loop state, its cyclic-message timers and its counters; the modes the
model implements and the checks of the values a host writes."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from wristctl.canbus.odrive import AxisState, ControlMode, InputMode
from wristctl.sim.config import ODriveModelSpec

CALIBRATION_STATES = frozenset({
    AxisState.FULL_CALIBRATION_SEQUENCE,
    AxisState.MOTOR_CALIBRATION,
    AxisState.ENCODER_INDEX_SEARCH,
    AxisState.ENCODER_OFFSET_CALIBRATION,
})


# Input modes the model implements, per control mode.
SUPPORTED_MODES: dict[ControlMode, frozenset[InputMode]] = {
    ControlMode.POSITION_CONTROL: frozenset({InputMode.PASSTHROUGH, InputMode.POS_FILTER,
                                             InputMode.TRAP_TRAJ}),
    ControlMode.VELOCITY_CONTROL: frozenset({InputMode.PASSTHROUGH, InputMode.VEL_RAMP}),
    ControlMode.TORQUE_CONTROL: frozenset({InputMode.PASSTHROUGH, InputMode.TORQUE_RAMP}),
}


# The firmware's defaults of what the host's frames do not set (ODrive 0.6
# controller config): ramp rates [rev/s², N·m/s] and the integrator limit [N·m].
VEL_RAMP_RATE_DEFAULT = 1.0


TORQUE_RAMP_RATE_DEFAULT = 0.01


VEL_INTEGRATOR_LIMIT_DEFAULT = math.inf


@dataclass
class AxisCounters:
    """What a virtual axis received and did not act on.

    Attributes
    ----------
    received : int
        Frames addressed to this node.
    malformed : int
        Frames the codec rejected (wrong DLC, unknown command id, bad RTR).
    unsupported : int
        Well-formed commands the model does not implement (e.g. Set_Input_Vel).
    rtr_answered : int
        Requests answered (RTR or empty data frames).
    sdo_errors : int
        SDO accesses answered with an error status.
    watchdog_trips : int
    reboots : int
    """

    received: int = 0
    malformed: int = 0
    unsupported: int = 0
    rtr_answered: int = 0
    sdo_errors: int = 0
    watchdog_trips: int = 0
    reboots: int = 0


@dataclass
class DriveConfig:
    """The drive's configuration: what a reboot restores from the saved copy.

    ``cascade`` holds what the motor model derives from it for its integration (set
    by the model, None until then); writing any field clears it, so it never
    outlives the values it was derived from.
    """

    control_mode: ControlMode | int
    input_mode: InputMode | int
    pos_gain: float
    vel_gain: float
    vel_integrator_gain: float
    velocity_limit: float
    current_limit: float
    traj_vel_limit: float
    traj_accel_limit: float
    traj_decel_limit: float
    traj_inertia: float
    enable_watchdog: bool
    watchdog_timeout: float
    vel_integrator_limit: float = VEL_INTEGRATOR_LIMIT_DEFAULT
    vel_ramp_rate: float = VEL_RAMP_RATE_DEFAULT
    torque_ramp_rate: float = TORQUE_RAMP_RATE_DEFAULT
    cascade: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def __setattr__(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)
        if name != "cascade":
            object.__setattr__(self, "cascade", None)

    @classmethod
    def defaults(cls, m: ODriveModelSpec) -> DriveConfig:
        """The configuration of a drive as shipped (the model's defaults)."""
        return cls(ControlMode.POSITION_CONTROL, InputMode.PASSTHROUGH,
                   m.position_bandwidth_rad_s, m.vel_gain, m.vel_integrator_gain,
                   m.velocity_limit_rev_s, m.current_limit_A, m.trap_traj_velocity_rev_s,
                   m.trap_traj_acceleration_rev_s2, m.trap_traj_acceleration_rev_s2, 0.0,
                   m.enable_watchdog, m.watchdog_timeout_s)


@dataclass
class ControllerLoop:
    """Controller state that a reboot resets."""

    input_pos: float = 0.0
    input_vel: float = 0.0
    input_torque: float = 0.0
    pos_setpoint: float = 0.0  # after the input filter / trajectory
    vel_setpoint: float = 0.0
    torque_setpoint: float = 0.0  # the feed-forward the trajectory adds (inertia · accel)
    integrator: float = 0.0


@dataclass
class CyclicTimers:
    """Cyclic messages: the k-th is due at ``start + k / rate`` (no accumulated drift)."""

    start: float
    rates: dict[str, float]
    count: dict[str, int] = field(default_factory=dict)

    _earliest: float | None = None

    def due(self, kind: str) -> float:
        """When the next message of ``kind`` is due [s]."""
        return self.start + self.count[kind] / self.rates[kind]

    def earliest(self) -> float:
        """The next due time of any timer (cached: the scheduler asks many times per
        frame, the counts change only when a frame is sent)."""
        if self._earliest is None:
            start, count = self.start, self.count
            e = math.inf  # = min(due(k) for k in rates), with due written out
            for k, rate in self.rates.items():
                d = start + count[k] / rate
                if d < e:
                    e = d
            self._earliest = e
        return self._earliest

    def advanced(self) -> None:
        """Forget the cached :meth:`earliest` after a count changed."""
        self._earliest = None


def modes_supported(control_mode: ControlMode | int, input_mode: InputMode | int) -> bool:
    """Whether the model implements ``input_mode`` in ``control_mode``."""
    allowed = SUPPORTED_MODES.get(control_mode)  # type: ignore[call-overload]
    return allowed is not None and input_mode in allowed


def checked(what: str, values: tuple[float, ...], *, positive: bool) -> float:
    """The first of ``values`` after checking all are finite and > 0 (``positive``) or
    >= 0; ValueError naming ``what`` otherwise."""
    ok = all(math.isfinite(v) and (v > 0.0 if positive else v >= 0.0) for v in values)
    if not ok:
        raise ValueError(f"{what}: values must be finite and {'>' if positive else '>='} 0, "
                         f"got {values}")
    return float(values[0])


def positive(what: str, *values: float) -> float:
    """The first of ``values`` after checking all are finite and > 0."""
    return checked(what, values, positive=True)


def nonnegative(what: str, *values: float) -> float:
    """The first of ``values`` after checking all are finite and >= 0."""
    return checked(what, values, positive=False)


def limit_value(what: str, value: float) -> float:
    """A limit: > 0, infinity (no limit) included."""
    if not value > 0.0:
        raise ValueError(f"{what} must be > 0 (inf: no limit), got {value}")
    return float(value)


def finite_value(what: str, value: float) -> float:
    """``value`` as a float; ValueError naming ``what`` when it is not finite."""
    if not math.isfinite(value):
        raise ValueError(f"{what} must be finite, got {value}")
    return float(value)
