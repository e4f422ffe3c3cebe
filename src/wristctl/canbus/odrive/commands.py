"""Host → drive messages: encoded by a host, decoded by a (virtual) drive.

Every ``encode_*`` returns a :class:`can.Message` and every ``decode_*`` takes one
and returns a frozen record.  Non-finite inputs raise :class:`ValueError`; the
fixed-point feed-forward fields of ``Set_Input_Pos`` (int16 × 0.001) raise
:class:`ValueError` on overflow instead of wrapping.  :func:`encode_request` builds
the RTR request for any requestable message.

Units are the drive's: motor turns [rev], rev/s, N·m at the motor, A.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import can

from wristctl.canbus.odrive.enums import AxisState, ControlMode, InputMode, RebootAction
from wristctl.canbus.odrive.layout import (
    CMD_ID_MASK,
    DLC,
    FF_SCALE,
    FLOAT32_MAX,
    INT16_MAX,
    INT16_MIN,
    REQUESTABLE,
    Command,
    arbitration_id,
    checked_node,
    command_frame,
    data_frame,
    enum_or_int,
    fixed_int16,
    float32,
    float_frame,
    float_pair_frame,
    split_arbitration_id,
)


def encode_estop(node_id: int) -> can.Message:
    """Estop (0x02): disarm the axis immediately and latch ESTOP_REQUESTED."""
    return command_frame(node_id, Command.ESTOP, b"")


def encode_set_axis_state(node_id: int, state: AxisState | int) -> can.Message:
    """Set_Axis_State (0x07): request axis state ``state`` (u32)."""
    if isinstance(state, bool):
        raise ValueError(f"state must be an AxisState, got {state!r}")
    value = AxisState(state)  # ValueError for a state the firmware does not define
    return command_frame(node_id, Command.SET_AXIS_STATE, struct.pack("<II", value, 0))


def encode_set_controller_mode(
    node_id: int, control_mode: ControlMode | int, input_mode: InputMode | int
) -> can.Message:
    """Set_Controller_Mode (0x0B): Control_Mode u32, Input_Mode u32."""
    cm = ControlMode(control_mode)
    im = InputMode(input_mode)
    return command_frame(node_id, Command.SET_CONTROLLER_MODE, struct.pack("<II", cm, im))


def encode_set_input_pos(
    node_id: int,
    position_rev: float,
    velocity_ff_rev_s: float = 0.0,
    torque_ff_Nm: float = 0.0,
) -> can.Message:
    """Set_Input_Pos (0x0C): the position setpoint with feed-forwards.

    Parameters
    ----------
    node_id : int
        Node id, 0..63.
    position_rev : float
        Input_Pos [rev], float32.
    velocity_ff_rev_s : float
        Vel_FF [rev/s], int16 × 0.001 (±32.767 rev/s), rounded to nearest.
    torque_ff_Nm : float
        Torque_FF [N·m at the motor], int16 × 0.001 (±32.767 N·m), rounded to nearest.

    Raises
    ------
    ValueError
        A value is not finite, or a feed-forward overflows its int16 field (values are
        never wrapped or clamped); or the node id is out of range.
    """
    return set_input_pos_frame(arbitration_id(node_id, _SET_INPUT_POS_CMD), position_rev,
                               velocity_ff_rev_s, torque_ff_Nm)


def set_input_pos_frame(setpoint_id: int, position_rev: float, velocity_ff_rev_s: float,
                        torque_ff_Nm: float) -> can.Message:
    """:func:`encode_set_input_pos` for a node whose Set_Input_Pos id ``setpoint_id``
    (``arbitration_id(node_id, Command.SET_INPUT_POS)``) the caller checked once: the
    setpoint of every control cycle.

    One range check of the three fields, then the precompiled struct; a value it
    refuses is checked again field by field for the message (units and errors as
    :func:`encode_set_input_pos`).
    """
    try:
        pos = float(position_rev)
        vel = round(float(velocity_ff_rev_s) / FF_SCALE)
        trq = round(float(torque_ff_Nm) / FF_SCALE)
        fits = (abs(pos) <= FLOAT32_MAX and INT16_MIN <= vel <= INT16_MAX
                and INT16_MIN <= trq <= INT16_MAX)
    except (OverflowError, ValueError):  # ±inf or NaN, before or after scaling
        fits = False
    if not fits:  # each field's own check raises, naming the field and its range
        pos = float32("position_rev", position_rev)
        vel = fixed_int16("velocity_ff_rev_s", velocity_ff_rev_s, "rev/s")
        trq = fixed_int16("torque_ff_Nm", torque_ff_Nm, "N·m")
    return data_frame(setpoint_id, _SET_INPUT_POS.pack(pos, vel, trq))


_SET_INPUT_POS = struct.Struct("<fhh")
# Looked up once: an enum member's look-up on its class costs a tenth of the encode.
_SET_INPUT_POS_CMD = Command.SET_INPUT_POS


def encode_set_limits(
    node_id: int, velocity_limit_rev_s: float, current_limit_A: float
) -> can.Message:
    """Set_Limits (0x0F): Velocity_Limit [rev/s] and Current_Limit [A], float32, both ≥ 0."""
    vel = float32("velocity_limit_rev_s", velocity_limit_rev_s)
    cur = float32("current_limit_A", current_limit_A)
    if vel < 0.0 or cur < 0.0:
        raise ValueError(f"limits must be >= 0, got velocity {vel} rev/s, current {cur} A")
    return command_frame(node_id, Command.SET_LIMITS, struct.pack("<ff", vel, cur))


def encode_clear_errors(node_id: int, identify: bool = False) -> can.Message:
    """Clear_Errors (0x18): clear the error state; ``identify`` blinks the LED."""
    return command_frame(node_id, Command.CLEAR_ERRORS, bytes([1 if identify else 0]))


def encode_request(node_id: int, cmd: Command) -> can.Message:
    """An RTR request for one of :data:`REQUESTABLE`; the DLC is the answer's length.

    An Address request on :data:`BROADCAST_NODE_ID` asks every drive on the bus.
    """
    cmd = Command(cmd)
    if cmd not in REQUESTABLE:
        names = ", ".join(c.name for c in REQUESTABLE)
        raise ValueError(f"{cmd.name} cannot be requested with RTR; requestable: {names}")
    return can.Message(
        arbitration_id=arbitration_id(node_id, cmd),
        is_extended_id=False,
        is_remote_frame=True,
        dlc=DLC[cmd],
    )







@dataclass(frozen=True)
class InputPos:
    """A decoded Set_Input_Pos (0x0C) command (what a simulated drive receives)."""

    node_id: int
    position_rev: float
    velocity_ff_rev_s: float
    torque_ff_Nm: float


@dataclass(frozen=True)
class ControllerModes:
    """A decoded Set_Controller_Mode (0x0B) command."""

    node_id: int
    control_mode: ControlMode | int
    input_mode: InputMode | int


@dataclass(frozen=True)
class Limits:
    """A decoded Set_Limits (0x0F) command."""

    node_id: int
    velocity_limit_rev_s: float
    current_limit_A: float


@dataclass(frozen=True)
class AxisStateRequest:
    """A decoded Set_Axis_State (0x07) command."""

    node_id: int
    state: AxisState | int


@dataclass(frozen=True)
class ClearErrors:
    """A decoded Clear_Errors (0x18) command."""

    node_id: int
    identify: bool


@dataclass(frozen=True)
class Estop:
    """A decoded Estop (0x02) command."""

    node_id: int


def decode_set_input_pos(msg: can.Message) -> InputPos:
    """Decode a Set_Input_Pos (0x0C) frame into physical units."""
    node = checked_node(msg, Command.SET_INPUT_POS)
    pos, vel, trq = struct.unpack("<fhh", bytes(msg.data))
    return InputPos(node, pos, vel * FF_SCALE, trq * FF_SCALE)


def decode_set_controller_mode(msg: can.Message) -> ControllerModes:
    """Decode a Set_Controller_Mode (0x0B) frame."""
    node = checked_node(msg, Command.SET_CONTROLLER_MODE)
    cm, im = struct.unpack("<II", bytes(msg.data))
    return ControllerModes(node, enum_or_int(ControlMode, cm), enum_or_int(InputMode, im))


def decode_set_limits(msg: can.Message) -> Limits:
    """Decode a Set_Limits (0x0F) frame."""
    node = checked_node(msg, Command.SET_LIMITS)
    vel, cur = struct.unpack("<ff", bytes(msg.data))
    return Limits(node, vel, cur)


def decode_set_axis_state(msg: can.Message) -> AxisStateRequest:
    """Decode a Set_Axis_State (0x07) frame."""
    node = checked_node(msg, Command.SET_AXIS_STATE)
    state, _pad = struct.unpack("<II", bytes(msg.data))
    return AxisStateRequest(node, enum_or_int(AxisState, state))


def decode_clear_errors(msg: can.Message) -> ClearErrors:
    """Decode a Clear_Errors (0x18) frame."""
    node = checked_node(msg, Command.CLEAR_ERRORS)
    return ClearErrors(node, bool(msg.data[0]))


def decode_estop(msg: can.Message) -> Estop:
    """Decode an Estop (0x02) frame."""
    return Estop(checked_node(msg, Command.ESTOP))


def is_request(msg: can.Message) -> bool:
    """True if ``msg`` asks a drive for a value: an RTR frame, or a data frame with no
    payload on the id of a :data:`REQUESTABLE` message (the 0.6 firmware answers both)."""
    if msg.is_extended_id or msg.is_error_frame:
        return False
    if msg.is_remote_frame:
        return True
    return msg.dlc == 0 and (msg.arbitration_id & CMD_ID_MASK) in _REQUESTABLE_IDS


def decode_request(msg: can.Message) -> tuple[int, Command]:
    """Decode a request (:func:`is_request`) into ``(node_id, command)``.

    Raises
    ------
    ValueError
        Neither an RTR frame nor an empty data frame, an extended id, or a command
        that is not requestable.
    """
    if not msg.is_remote_frame and msg.dlc != 0:
        raise ValueError(f"expected a remote (RTR) frame or an empty data frame, got a data "
                         f"frame with DLC {msg.dlc}")
    if msg.is_extended_id:
        raise ValueError(f"expected a standard 11-bit id, got extended 0x{msg.arbitration_id:X}")
    node, cmd_id = split_arbitration_id(msg.arbitration_id)
    try:
        cmd = Command(cmd_id)
    except ValueError:
        raise ValueError(f"unknown command id 0x{cmd_id:02X} in RTR request") from None
    if cmd not in REQUESTABLE:
        raise ValueError(f"{cmd.name} is not requestable with RTR")
    return node, cmd


_REQUESTABLE_IDS = frozenset(int(c) for c in REQUESTABLE)







def encode_set_input_vel(node_id: int, velocity_rev_s: float,
                         torque_ff_Nm: float = 0.0) -> can.Message:
    """Set_Input_Vel (0x0D): Input_Vel [rev/s] and Input_Torque_FF [N·m], float32.

    In position control both act as feed-forwards of the cascade (the firmware's
    ``input_vel`` and ``input_torque``).
    """
    return float_pair_frame(node_id, Command.SET_INPUT_VEL, ("velocity_rev_s", velocity_rev_s),
                            ("torque_ff_Nm", torque_ff_Nm))


def encode_set_input_torque(node_id: int, torque_Nm: float) -> can.Message:
    """Set_Input_Torque (0x0E): Input_Torque [N·m], float32 (a feed-forward in position
    and velocity control)."""
    return float_frame(node_id, Command.SET_INPUT_TORQUE, "torque_Nm", torque_Nm)


def encode_set_traj_vel_limit(node_id: int, velocity_rev_s: float) -> can.Message:
    """Set_Traj_Vel_Limit (0x11): TRAP_TRAJ cruise velocity [rev/s], float32."""
    return float_frame(node_id, Command.SET_TRAJ_VEL_LIMIT, "velocity_rev_s", velocity_rev_s)


def encode_set_traj_accel_limits(node_id: int, accel_rev_s2: float,
                                 decel_rev_s2: float) -> can.Message:
    """Set_Traj_Accel_Limits (0x12): TRAP_TRAJ acceleration and deceleration [rev/s²]."""
    return float_pair_frame(node_id, Command.SET_TRAJ_ACCEL_LIMITS, ("accel_rev_s2", accel_rev_s2),
                            ("decel_rev_s2", decel_rev_s2))


def encode_set_traj_inertia(node_id: int, inertia_Nm_per_rev_s2: float) -> can.Message:
    """Set_Traj_Inertia (0x13): TRAP_TRAJ torque feed-forward per acceleration
    [N·m/(rev/s²)]."""
    return float_frame(node_id, Command.SET_TRAJ_INERTIA, "inertia_Nm_per_rev_s2",
                       inertia_Nm_per_rev_s2)


def encode_set_absolute_position(node_id: int, position_rev: float) -> can.Message:
    """Set_Absolute_Position (0x19): make the position estimate read ``position_rev``."""
    return float_frame(node_id, Command.SET_ABSOLUTE_POSITION, "position_rev", position_rev)


def encode_set_pos_gain(node_id: int, pos_gain: float) -> can.Message:
    """Set_Pos_Gain (0x1A): ``pos_gain`` [(rev/s)/rev], float32."""
    return float_frame(node_id, Command.SET_POS_GAIN, "pos_gain", pos_gain)


def encode_set_vel_gains(node_id: int, vel_gain: float,
                         vel_integrator_gain: float) -> can.Message:
    """Set_Vel_Gains (0x1B): ``vel_gain`` [N·m/(rev/s)], ``vel_integrator_gain`` [N·m/rev]."""
    return float_pair_frame(node_id, Command.SET_VEL_GAINS, ("vel_gain", vel_gain),
                            ("vel_integrator_gain", vel_integrator_gain))


def encode_reboot(node_id: int, action: RebootAction | int = RebootAction.REBOOT) -> can.Message:
    """Reboot (0x16): Action u8 (reboot, save / erase configuration, enter DFU)."""
    return command_frame(node_id, Command.REBOOT, bytes([RebootAction(action)]))


@dataclass(frozen=True)
class FloatCommand:
    """A decoded one- or two-float host command (Set_Input_Vel, Set_Input_Torque,
    Set_Traj_*, Set_Absolute_Position, Set_Pos_Gain, Set_Vel_Gains).  ``b`` is 0.0 for
    the one-float frames."""

    node_id: int
    command: Command
    a: float
    b: float


@dataclass(frozen=True)
class Reboot:
    """A decoded Reboot (0x16) command."""

    node_id: int
    action: RebootAction | int


FLOAT_COMMANDS = frozenset({
    Command.SET_INPUT_VEL, Command.SET_INPUT_TORQUE, Command.SET_TRAJ_VEL_LIMIT,
    Command.SET_TRAJ_ACCEL_LIMITS, Command.SET_TRAJ_INERTIA, Command.SET_ABSOLUTE_POSITION,
    Command.SET_POS_GAIN, Command.SET_VEL_GAINS,
})
"""Host commands whose payload is one or two float32 (decoded by :func:`decode_float_command`)."""


def decode_float_command(msg: can.Message) -> FloatCommand:
    """Decode one of :data:`FLOAT_COMMANDS`; non-finite values raise ValueError."""
    _node, cmd_id = split_arbitration_id(msg.arbitration_id)
    try:
        cmd = Command(cmd_id)
    except ValueError:
        raise ValueError(f"unknown command id 0x{cmd_id:02X}") from None
    if cmd not in FLOAT_COMMANDS:
        raise ValueError(f"{cmd.name} is not a float command; expected one of "
                         f"{sorted(c.name for c in FLOAT_COMMANDS)}")
    node = checked_node(msg, cmd)
    a, b = struct.unpack("<ff", bytes(msg.data))
    one = cmd in (Command.SET_INPUT_TORQUE, Command.SET_TRAJ_VEL_LIMIT,
                  Command.SET_TRAJ_INERTIA, Command.SET_ABSOLUTE_POSITION, Command.SET_POS_GAIN)
    if one:
        b = 0.0
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ValueError(f"{cmd.name} values must be finite, got {a}, {b}")
    return FloatCommand(node, cmd, a, b)


def decode_reboot(msg: can.Message) -> Reboot:
    """Decode a Reboot (0x16) frame."""
    node = checked_node(msg, Command.REBOOT)
    return Reboot(node, enum_or_int(RebootAction, msg.data[0]))
