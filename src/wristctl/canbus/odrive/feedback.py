"""Drive → host messages: what a drive sends cyclically or in answer to a request.

Every ``encode_*`` builds the frame as a drive sends it (the virtual drive and the
tests use them) and every ``decode_*`` returns a frozen record; a frame with the
wrong id, DLC or RTR flag raises :class:`ValueError` stating what was expected.
Units are the drive's: motor turns [rev], rev/s, N·m at the motor, A, °C, V, W.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import can

from wristctl.canbus.odrive.enums import AxisError, AxisState, ProcedureResult
from wristctl.canbus.odrive.layout import (
    SERIAL_NUMBER_MAX,
    Command,
    NodeAddress,
    checked_node,
    command_frame,
    float_pair_frame,
    uint32,
)


@dataclass(frozen=True)
class Heartbeat:
    """Heartbeat (0x01), sent cyclically by the drive.

    Attributes
    ----------
    node_id : int
    axis_error : AxisError
        Active error bits.
    axis_state : AxisState or int
        Current state (an int if the firmware reports a state this codec does not name).
    procedure_result : ProcedureResult or int
    trajectory_done : bool
    """

    node_id: int
    axis_error: AxisError
    axis_state: AxisState | int
    procedure_result: ProcedureResult | int
    trajectory_done: bool


@dataclass(frozen=True)
class ErrorStatus:
    """Get_Error (0x03) answer: active errors and the reason of the last disarm."""

    node_id: int
    active_errors: AxisError
    disarm_reason: AxisError


@dataclass(frozen=True)
class EncoderEstimates:
    """Get_Encoder_Estimates (0x09): position [rev] and velocity [rev/s] of the motor."""

    node_id: int
    position_rev: float
    velocity_rev_s: float


@dataclass(frozen=True)
class Iq:
    """Get_Iq (0x14): quadrature current setpoint and measurement [A]."""

    node_id: int
    iq_setpoint_A: float
    iq_measured_A: float


@dataclass(frozen=True)
class Torques:
    """Get_Torques (0x1C): torque target and estimate [N·m at the motor]."""

    node_id: int
    torque_target_Nm: float
    torque_estimate_Nm: float


@dataclass(frozen=True)
class Version:
    """Get_Version (0x00): protocol, hardware and firmware version."""

    node_id: int
    protocol_version: int
    hw_version: tuple[int, int, int]
    fw_version: tuple[int, int, int]
    fw_unreleased: int


@dataclass(frozen=True)
class Temperature:
    """Get_Temperature (0x15): inverter (FET) and motor temperature [°C]."""

    node_id: int
    fet_temperature_C: float
    motor_temperature_C: float


@dataclass(frozen=True)
class BusVoltageCurrent:
    """Get_Bus_Voltage_Current (0x17): DC bus voltage [V] and current [A]."""

    node_id: int
    bus_voltage_V: float
    bus_current_A: float


@dataclass(frozen=True)
class Powers:
    """Get_Powers (0x1D): electrical and mechanical power [W]."""

    node_id: int
    electrical_power_W: float
    mechanical_power_W: float


@dataclass(frozen=True)
class Address:
    """Address (0x06): a node id and the drive's 48-bit serial number."""

    node_id: int
    serial_number: int


def encode_heartbeat(
    node_id: int,
    axis_error: AxisError | int,
    axis_state: AxisState | int,
    procedure_result: ProcedureResult | int = ProcedureResult.SUCCESS,
    trajectory_done: bool = False,
) -> can.Message:
    """Heartbeat (0x01) as a drive sends it (used by simulated drives and tests)."""
    err = uint32("axis_error", int(axis_error))
    state, result = int(axis_state), int(procedure_result)
    if not (0 <= state <= 0xFF and 0 <= result <= 0xFF):
        raise ValueError(f"axis_state and procedure_result must be u8, got {state}, {result}")
    payload = struct.pack("<IBBBB", err, state, result, 1 if trajectory_done else 0, 0)
    return command_frame(node_id, Command.HEARTBEAT, payload)


def decode_heartbeat(msg: can.Message) -> Heartbeat:
    """Decode a Heartbeat (0x01) frame."""
    node = checked_node(msg, Command.HEARTBEAT)
    err, state, result, flags, _reserved = _HEARTBEAT.unpack(msg.data)
    return Heartbeat(
        node_id=node,
        axis_error=AxisError.NONE if err == 0 else AxisError(err),  # the usual case, fast
        axis_state=_AXIS_STATES.get(state, state),  # enum_or_int, by table
        procedure_result=_PROCEDURE_RESULTS.get(result, result),
        trajectory_done=bool(flags & 0x01),
    )


_HEARTBEAT = struct.Struct("<IBBBB")


_TWO_FLOAT32 = struct.Struct("<ff")


_AXIS_STATES = {int(s): s for s in AxisState}


_PROCEDURE_RESULTS = {int(r): r for r in ProcedureResult}


def encode_error_status(node_id: int, active_errors: int, disarm_reason: int) -> can.Message:
    """Get_Error (0x03) answer as a drive sends it."""
    payload = struct.pack(
        "<II", uint32("active_errors", int(active_errors)),
        uint32("disarm_reason", int(disarm_reason)),
    )
    return command_frame(node_id, Command.GET_ERROR, payload)


def decode_error_status(msg: can.Message) -> ErrorStatus:
    """Decode a Get_Error (0x03) answer."""
    node = checked_node(msg, Command.GET_ERROR)
    active, disarm = struct.unpack("<II", bytes(msg.data))
    return ErrorStatus(node, AxisError(active), AxisError(disarm))


def encode_encoder_estimates(
    node_id: int, position_rev: float, velocity_rev_s: float
) -> can.Message:
    """Get_Encoder_Estimates (0x09) answer as a drive sends it."""
    return float_pair_frame(
        node_id, Command.GET_ENCODER_ESTIMATES,
        ("position_rev", position_rev), ("velocity_rev_s", velocity_rev_s),
    )


def decode_encoder_estimates(msg: can.Message) -> EncoderEstimates:
    """Decode a Get_Encoder_Estimates (0x09) frame."""
    return EncoderEstimates(*unpack_encoder_estimates(msg))


def unpack_encoder_estimates(msg: can.Message) -> tuple[int, float, float]:
    """:func:`decode_encoder_estimates` as a tuple: node id, position [rev], velocity
    [rev/s] (the driver's per-frame path; the frozen record costs more than the decode).
    """
    node = checked_node(msg, Command.GET_ENCODER_ESTIMATES)
    pos, vel = _TWO_FLOAT32.unpack(msg.data)
    return node, pos, vel


def encode_iq(node_id: int, iq_setpoint_A: float, iq_measured_A: float) -> can.Message:
    """Get_Iq (0x14) answer as a drive sends it."""
    return float_pair_frame(
        node_id, Command.GET_IQ, ("iq_setpoint_A", iq_setpoint_A), ("iq_measured_A", iq_measured_A)
    )


def decode_iq(msg: can.Message) -> Iq:
    """Decode a Get_Iq (0x14) frame."""
    return Iq(*unpack_iq(msg))


def unpack_iq(msg: can.Message) -> tuple[int, float, float]:
    """:func:`decode_iq` as a tuple: node id, Iq setpoint [A], Iq measured [A]."""
    node = checked_node(msg, Command.GET_IQ)
    sp, meas = _TWO_FLOAT32.unpack(msg.data)
    return node, sp, meas


def encode_torques(node_id: int, torque_target_Nm: float, torque_estimate_Nm: float) -> can.Message:
    """Get_Torques (0x1C) answer as a drive sends it."""
    return float_pair_frame(
        node_id, Command.GET_TORQUES,
        ("torque_target_Nm", torque_target_Nm), ("torque_estimate_Nm", torque_estimate_Nm),
    )


def decode_torques(msg: can.Message) -> Torques:
    """Decode a Get_Torques (0x1C) frame."""
    node = checked_node(msg, Command.GET_TORQUES)
    target, estimate = struct.unpack("<ff", bytes(msg.data))
    return Torques(node, target, estimate)


def encode_version(node_id: int, hw_version: tuple[int, int, int],
                   fw_version: tuple[int, int, int], fw_unreleased: int = 0,
                   protocol_version: int = 2) -> can.Message:
    """Get_Version (0x00) answer as a drive sends it (protocol version 2 in 0.6)."""
    fields = (protocol_version, *hw_version, *fw_version, fw_unreleased)
    if len(fields) != 8 or not all(isinstance(x, int) and 0 <= x <= 0xFF for x in fields):
        raise ValueError(f"version fields must be 8 u8 values, got {fields}")
    return command_frame(node_id, Command.GET_VERSION, bytes(fields))


def decode_version(msg: can.Message) -> Version:
    """Decode a Get_Version (0x00) frame."""
    node = checked_node(msg, Command.GET_VERSION)
    b = bytes(msg.data)
    return Version(node, b[0], (b[1], b[2], b[3]), (b[4], b[5], b[6]), b[7])


def encode_temperature(node_id: int, fet_temperature_C: float,
                       motor_temperature_C: float) -> can.Message:
    """Get_Temperature (0x15) answer as a drive sends it."""
    return float_pair_frame(node_id, Command.GET_TEMPERATURE,
                       ("fet_temperature_C", fet_temperature_C),
                       ("motor_temperature_C", motor_temperature_C))


def decode_temperature(msg: can.Message) -> Temperature:
    """Decode a Get_Temperature (0x15) frame."""
    node = checked_node(msg, Command.GET_TEMPERATURE)
    return Temperature(node, *struct.unpack("<ff", bytes(msg.data)))


def encode_bus_voltage_current(node_id: int, bus_voltage_V: float,
                               bus_current_A: float) -> can.Message:
    """Get_Bus_Voltage_Current (0x17) answer as a drive sends it."""
    return float_pair_frame(node_id, Command.GET_BUS_VOLTAGE_CURRENT,
                       ("bus_voltage_V", bus_voltage_V), ("bus_current_A", bus_current_A))


def decode_bus_voltage_current(msg: can.Message) -> BusVoltageCurrent:
    """Decode a Get_Bus_Voltage_Current (0x17) frame."""
    node = checked_node(msg, Command.GET_BUS_VOLTAGE_CURRENT)
    return BusVoltageCurrent(node, *struct.unpack("<ff", bytes(msg.data)))


def encode_powers(node_id: int, electrical_power_W: float,
                  mechanical_power_W: float) -> can.Message:
    """Get_Powers (0x1D) answer as a drive sends it."""
    return float_pair_frame(node_id, Command.GET_POWERS, ("electrical_power_W", electrical_power_W),
                       ("mechanical_power_W", mechanical_power_W))


def decode_powers(msg: can.Message) -> Powers:
    """Decode a Get_Powers (0x1D) frame."""
    node = checked_node(msg, Command.GET_POWERS)
    return Powers(node, *struct.unpack("<ff", bytes(msg.data)))


def encode_address(node_id: int, serial_number: int) -> can.Message:
    """Address (0x06): Node_ID u8 and Serial_Number u48.

    Sent by a drive in answer to an Address request; sent by a host, it gives the
    drive with ``serial_number`` the node id ``node_id``.
    """
    NodeAddress(node_id)
    if isinstance(serial_number, bool) or not isinstance(serial_number, int) \
            or not 0 <= serial_number <= SERIAL_NUMBER_MAX:
        raise ValueError(f"serial_number must be an int in [0, 2**48 - 1], got {serial_number!r}")
    payload = bytes([node_id]) + serial_number.to_bytes(6, "little") + b"\x00"
    return command_frame(node_id, Command.ADDRESS, payload)


def decode_address(msg: can.Message) -> Address:
    """Decode an Address (0x06) data frame (the node id is the payload's)."""
    checked_node(msg, Command.ADDRESS)
    b = bytes(msg.data)
    return Address(b[0], int.from_bytes(b[1:7], "little"))
