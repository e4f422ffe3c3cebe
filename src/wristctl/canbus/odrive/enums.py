"""The ODrive's named numbers (firmware 0.6): axis states, modes, procedure results,
reboot actions, and the error bits with their text (:func:`describe_errors`)."""

from __future__ import annotations

from enum import IntEnum, IntFlag

from wristctl.canbus.odrive.layout import UINT32_MAX


class AxisState(IntEnum):
    """``ODrive.Axis.AxisState`` (firmware 0.6)."""

    UNDEFINED = 0
    IDLE = 1
    STARTUP_SEQUENCE = 2
    FULL_CALIBRATION_SEQUENCE = 3
    MOTOR_CALIBRATION = 4
    SENSORLESS_CONTROL = 5
    ENCODER_INDEX_SEARCH = 6
    ENCODER_OFFSET_CALIBRATION = 7
    CLOSED_LOOP_CONTROL = 8
    LOCKIN_SPIN = 9
    ENCODER_DIR_FIND = 10
    HOMING = 11
    ENCODER_HALL_POLARITY_CALIBRATION = 12
    ENCODER_HALL_PHASE_CALIBRATION = 13
    ANTICOGGING_CALIBRATION = 14


class ControlMode(IntEnum):
    """``ODrive.Controller.ControlMode``."""

    VOLTAGE_CONTROL = 0
    TORQUE_CONTROL = 1
    VELOCITY_CONTROL = 2
    POSITION_CONTROL = 3


class InputMode(IntEnum):
    """``ODrive.Controller.InputMode``."""

    INACTIVE = 0
    PASSTHROUGH = 1
    VEL_RAMP = 2
    POS_FILTER = 3
    MIX_CHANNELS = 4
    TRAP_TRAJ = 5
    TORQUE_RAMP = 6
    MIRROR = 7
    TUNING = 8


class ProcedureResult(IntEnum):
    """``ODrive.ProcedureResult``: outcome of the last state-machine procedure."""

    SUCCESS = 0
    BUSY = 1
    CANCELLED = 2
    DISARMED = 3
    NO_RESPONSE = 4
    POLE_PAIR_CPR_MISMATCH = 5
    PHASE_RESISTANCE_OUT_OF_RANGE = 6
    PHASE_INDUCTANCE_OUT_OF_RANGE = 7
    UNBALANCED_PHASES = 8
    INVALID_MOTOR_TYPE = 9
    ILLEGAL_HALL_STATE = 10
    TIMEOUT = 11
    HOMING_WITHOUT_ENDSTOP = 12
    INVALID_STATE = 13
    NOT_CALIBRATED = 14
    NOT_CONVERGING = 15


class RebootAction(IntEnum):
    """Action byte of Reboot (0x16)."""

    REBOOT = 0
    SAVE_CONFIGURATION = 1
    ERASE_CONFIGURATION = 2
    ENTER_DFU_MODE = 3


class AxisError(IntFlag):
    """``ODrive.Error`` bits (firmware 0.6): Axis_Error, Active_Errors, Disarm_Reason."""

    NONE = 0
    INITIALIZING = 0x1
    SYSTEM_LEVEL = 0x2
    TIMING_ERROR = 0x4
    MISSING_ESTIMATE = 0x8
    BAD_CONFIG = 0x10
    DRV_FAULT = 0x20
    MISSING_INPUT = 0x40
    DC_BUS_OVER_VOLTAGE = 0x100
    DC_BUS_UNDER_VOLTAGE = 0x200
    DC_BUS_OVER_CURRENT = 0x400
    DC_BUS_OVER_REGEN_CURRENT = 0x800
    CURRENT_LIMIT_VIOLATION = 0x1000
    MOTOR_OVER_TEMP = 0x2000
    INVERTER_OVER_TEMP = 0x4000
    VELOCITY_LIMIT_VIOLATION = 0x8000
    POSITION_LIMIT_VIOLATION = 0x10000
    WATCHDOG_TIMER_EXPIRED = 0x1000000
    ESTOP_REQUESTED = 0x2000000
    SPINOUT_DETECTED = 0x4000000
    BRAKE_RESISTOR_DISARMED = 0x8000000
    THERMISTOR_DISCONNECTED = 0x10000000
    CALIBRATION_ERROR = 0x40000000


AXIS_ERROR_TEXT: dict[AxisError, str] = {
    AxisError.INITIALIZING: "the drive is initialising or reconfiguring",
    AxisError.SYSTEM_LEVEL: "unexpected system-level error (memory, stack, frozen thread, "
    "failed assertion)",
    AxisError.TIMING_ERROR: "an internal hard timing requirement was violated (system overload)",
    AxisError.MISSING_ESTIMATE: "the position, velocity or phase estimate was invalid",
    AxisError.BAD_CONFIG: "the drive configuration is invalid or incomplete",
    AxisError.DRV_FAULT: "the gate driver chip reported a fault",
    AxisError.MISSING_INPUT: "no value was provided for input_pos, input_vel or input_torque",
    AxisError.DC_BUS_OVER_VOLTAGE: "DC bus voltage above the over-voltage trip level",
    AxisError.DC_BUS_UNDER_VOLTAGE: "DC bus voltage below the under-voltage trip level",
    AxisError.DC_BUS_OVER_CURRENT: "too much current drawn from the DC bus",
    AxisError.DC_BUS_OVER_REGEN_CURRENT: "too much current regenerated into the DC bus",
    AxisError.CURRENT_LIMIT_VIOLATION: "motor current exceeded the hard current limit",
    AxisError.MOTOR_OVER_TEMP: "motor temperature above its upper limit",
    AxisError.INVERTER_OVER_TEMP: "inverter temperature above its upper limit",
    AxisError.VELOCITY_LIMIT_VIOLATION: "velocity exceeded the velocity limit",
    AxisError.POSITION_LIMIT_VIOLATION: "position exceeded the position limit",
    AxisError.WATCHDOG_TIMER_EXPIRED: "the axis watchdog expired (commands stopped arriving)",
    AxisError.ESTOP_REQUESTED: "an emergency stop was requested",
    AxisError.SPINOUT_DETECTED: "spin-out detected (electrical and mechanical power disagree)",
    AxisError.BRAKE_RESISTOR_DISARMED: "the brake resistor was disarmed",
    AxisError.THERMISTOR_DISCONNECTED: "the motor thermistor is disconnected",
    AxisError.CALIBRATION_ERROR: "a calibration procedure failed",
}


def describe_errors(bits: int) -> str:
    """Return the text of every error bit set in ``bits``.

    Parameters
    ----------
    bits : int
        An ``ODrive.Error`` bit field (Axis_Error, Active_Errors or Disarm_Reason).

    Returns
    -------
    str
        ``"no error"``, or ``"NAME (text); ..."`` for every known bit, plus
        ``"unknown bits 0x..."`` for bits this table does not name.
    """
    if not 0 <= bits <= UINT32_MAX:
        raise ValueError(f"error bits must be a uint32, got {bits!r}")
    if bits == 0:
        return "no error"
    parts = []
    known = 0
    for flag, text in AXIS_ERROR_TEXT.items():
        if bits & flag:
            parts.append(f"{flag.name} ({text})")
            known |= flag
    unknown = bits & ~known
    if unknown:
        parts.append(f"unknown bits 0x{unknown:08X}")
    return "; ".join(parts)
