"""ODrive CANSimple codec, firmware 0.6 layout (pure functions, no I/O).

Frame layout (``docs/canbus.md``): standard 11-bit arbitration id ``node_id << 5 | cmd_id``,
payload little-endian, floats IEEE-754 binary32.  A ``Get_*`` value is requested
with a remote (RTR) frame of the same id; the request's DLC equals the length of the
answer so that a request and an answer sent at the same moment arbitrate identically
(ISO 11898-1 recommends matching DLCs for RTR frames).

Every ``encode_*`` returns a :class:`can.Message` and every ``decode_*`` takes one and
returns a frozen dataclass.  A frame with the wrong id, DLC or RTR flag raises
:class:`ValueError` stating what was expected.  Non-finite inputs raise
:class:`ValueError`; the fixed-point feed-forward fields of ``Set_Input_Pos``
(int16 × 0.001) raise :class:`ValueError` on overflow instead of wrapping.

Units are the drive's: motor turns [rev], rev/s, N·m at the motor, A.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum, IntFlag

import can

NODE_ID_MAX = 0x3F
"""Largest node id a standard 11-bit id can carry (6 bits)."""

CMD_ID_BITS = 5
CMD_ID_MASK = (1 << CMD_ID_BITS) - 1
STANDARD_ID_MAX = 0x7FF
"""Largest standard (11-bit) CAN arbitration id."""
FLOAT32_MAX = 3.4028234663852886e38
"""Largest finite IEEE-754 float32, the range of every float field of CANSimple."""

FF_SCALE = 0.001
"""Scale of the int16 feed-forward fields of Set_Input_Pos [rev/s or N·m per LSB]."""

_INT16_MIN, _INT16_MAX = -(1 << 15), (1 << 15) - 1
_UINT32_MAX = (1 << 32) - 1


class Command(IntEnum):
    """CANSimple command ids (the low 5 bits of the arbitration id)."""

    GET_VERSION = 0x00
    HEARTBEAT = 0x01
    ESTOP = 0x02
    GET_ERROR = 0x03
    RX_SDO = 0x04
    TX_SDO = 0x05
    ADDRESS = 0x06
    SET_AXIS_STATE = 0x07
    GET_ENCODER_ESTIMATES = 0x09
    SET_CONTROLLER_MODE = 0x0B
    SET_INPUT_POS = 0x0C
    SET_INPUT_VEL = 0x0D
    SET_INPUT_TORQUE = 0x0E
    SET_LIMITS = 0x0F
    SET_TRAJ_VEL_LIMIT = 0x11
    SET_TRAJ_ACCEL_LIMITS = 0x12
    SET_TRAJ_INERTIA = 0x13
    GET_IQ = 0x14
    GET_TEMPERATURE = 0x15
    REBOOT = 0x16
    GET_BUS_VOLTAGE_CURRENT = 0x17
    CLEAR_ERRORS = 0x18
    SET_ABSOLUTE_POSITION = 0x19
    SET_POS_GAIN = 0x1A
    SET_VEL_GAINS = 0x1B
    GET_TORQUES = 0x1C
    GET_POWERS = 0x1D
    ENTER_DFU_MODE = 0x1F


# Frames a drive sends to the host (answers and cyclic messages); everything else
# on a drive's id range comes from a host.
DRIVE_TO_HOST = frozenset(
    {
        Command.GET_VERSION,
        Command.HEARTBEAT,
        Command.GET_ERROR,
        Command.TX_SDO,
        Command.GET_ENCODER_ESTIMATES,
        Command.GET_IQ,
        Command.GET_TEMPERATURE,
        Command.GET_BUS_VOLTAGE_CURRENT,
        Command.GET_TORQUES,
        Command.GET_POWERS,
    }
)

# Payload length of each frame this codec handles [bytes] (the official DBC's).
DLC: dict[Command, int] = {
    Command.GET_VERSION: 8,
    Command.HEARTBEAT: 8,
    Command.ESTOP: 0,
    Command.GET_ERROR: 8,
    Command.RX_SDO: 8,
    Command.TX_SDO: 8,
    Command.ADDRESS: 8,
    Command.SET_AXIS_STATE: 8,  # u32 + 4 zero bytes, as the ODrive DBC declares
    Command.GET_ENCODER_ESTIMATES: 8,
    Command.SET_CONTROLLER_MODE: 8,
    Command.SET_INPUT_POS: 8,
    Command.SET_INPUT_VEL: 8,
    Command.SET_INPUT_TORQUE: 8,
    Command.SET_LIMITS: 8,
    Command.SET_TRAJ_VEL_LIMIT: 8,
    Command.SET_TRAJ_ACCEL_LIMITS: 8,
    Command.SET_TRAJ_INERTIA: 8,
    Command.GET_IQ: 8,
    Command.GET_TEMPERATURE: 8,
    Command.REBOOT: 1,
    Command.GET_BUS_VOLTAGE_CURRENT: 8,
    Command.CLEAR_ERRORS: 1,
    Command.SET_ABSOLUTE_POSITION: 8,
    Command.SET_POS_GAIN: 8,
    Command.SET_VEL_GAINS: 8,
    Command.GET_TORQUES: 8,
    Command.GET_POWERS: 8,
    Command.ENTER_DFU_MODE: 0,
}

# The feedback a drive can send cyclically (ODrive 0.6 ``can.config`` rate keys,
# named as in motors.yaml's ``cyclic_rates_hz``), and the frame each one is.
CYCLIC_COMMANDS: dict[str, Command] = {
    "heartbeat": Command.HEARTBEAT,
    "encoder_estimates": Command.GET_ENCODER_ESTIMATES,
    "iq": Command.GET_IQ,
    "torques": Command.GET_TORQUES,
    "error": Command.GET_ERROR,
}

# The frames a host may request with an RTR frame (or, as the 0.6 firmware also
# accepts, a data frame with no payload): every Get_* message, the Heartbeat, and
# Address (discovery).  The answer has the same id.
REQUESTABLE = (
    Command.GET_VERSION,
    Command.HEARTBEAT,
    Command.GET_ERROR,
    Command.ADDRESS,
    Command.GET_ENCODER_ESTIMATES,
    Command.GET_IQ,
    Command.GET_TEMPERATURE,
    Command.GET_BUS_VOLTAGE_CURRENT,
    Command.GET_TORQUES,
    Command.GET_POWERS,
)

BROADCAST_NODE_ID = NODE_ID_MAX
"""Node id 0x3F: an Address request on it is answered by every drive (discovery)."""

SERIAL_NUMBER_MAX = (1 << 48) - 1
"""Largest serial number the Address frame carries (48 bits)."""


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


class SdoOpcode(IntEnum):
    """Opcode of RxSdo (0x04)."""

    READ = 0
    WRITE = 1


class SdoStatus(IntEnum):
    """What the virtual drive puts in TxSdo's Reserved0 byte.

    The firmware leaves the byte 0 and does not answer an access it cannot serve;
    the virtual drive answers it with one of these codes (Value 0) so that a client
    sees at once why instead of timing out.
    """

    OK = 0
    UNKNOWN_ENDPOINT = 1
    READ_ONLY = 2
    BAD_VALUE = 3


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
    if not 0 <= bits <= _UINT32_MAX:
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


@dataclass(frozen=True)
class NodeAddress:
    """A CANSimple node: its 6-bit node id."""

    node_id: int

    def __post_init__(self) -> None:
        if isinstance(self.node_id, bool) or not isinstance(self.node_id, int):
            raise ValueError(f"node_id must be an int, got {self.node_id!r}")
        if not 0 <= self.node_id <= NODE_ID_MAX:
            raise ValueError(f"node_id must be in [0, {NODE_ID_MAX}], got {self.node_id}")

    def arbitration_id(self, cmd: Command) -> int:
        """Return the 11-bit arbitration id of command ``cmd`` for this node."""
        return (self.node_id << CMD_ID_BITS) | int(cmd)


def arbitration_id(node_id: int, cmd: Command) -> int:
    """Return ``node_id << 5 | cmd`` after checking the node id range."""
    if type(node_id) is int and 0 <= node_id <= NODE_ID_MAX:  # the per-frame fast path
        return (node_id << CMD_ID_BITS) | int(cmd)
    return NodeAddress(node_id).arbitration_id(cmd)


def split_arbitration_id(arbitration_id: int) -> tuple[int, int]:
    """Split a standard id into ``(node_id, cmd_id)``; ``cmd_id`` may be unknown."""
    if not 0 <= arbitration_id <= STANDARD_ID_MAX:
        raise ValueError(f"expected an 11-bit arbitration id, got 0x{arbitration_id:X}")
    return arbitration_id >> CMD_ID_BITS, arbitration_id & CMD_ID_MASK


# ----------------------------------------------------------------------------- helpers


def _finite(name: str, value: float) -> float:
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def _float32(name: str, value: float) -> float:
    x = _finite(name, value)
    # struct would raise OverflowError; say what is allowed instead.
    if abs(x) > FLOAT32_MAX:
        raise ValueError(f"{name} = {x} does not fit an IEEE-754 float32")
    return x


def _uint32(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an int, got {value!r}")
    if not 0 <= value <= _UINT32_MAX:
        raise ValueError(f"{name} must be a uint32, got {value}")
    return int(value)


def _fixed_int16(name: str, value: float, unit: str) -> int:
    x = _finite(name, value)
    scaled = x / FF_SCALE  # ±inf for the largest finite values: an overflow too
    raw = round(scaled) if math.isfinite(scaled) else scaled
    if not _INT16_MIN <= raw <= _INT16_MAX:
        lo, hi = _INT16_MIN * FF_SCALE, _INT16_MAX * FF_SCALE
        raise ValueError(
            f"{name} = {x} {unit} overflows the int16 x {FF_SCALE} field; "
            f"allowed [{lo:.3f}, {hi:.3f}] {unit}"
        )
    return raw


def _data(node_id: int, cmd: Command, payload: bytes) -> can.Message:
    return can.Message(
        arbitration_id=arbitration_id(node_id, cmd),
        is_extended_id=False,
        dlc=len(payload),
        data=payload,
    )


def _check(msg: can.Message, cmd: Command, *, node_id: int | None = None) -> int:
    """Validate id, RTR flag and DLC of a received frame; return its node id."""
    if msg.is_extended_id:
        raise ValueError(
            f"expected a standard 11-bit id for {cmd.name}, got extended id "
            f"0x{msg.arbitration_id:X}"
        )
    node, cmd_id = split_arbitration_id(msg.arbitration_id)
    if cmd_id != cmd:
        raise ValueError(
            f"expected command {cmd.name} (0x{int(cmd):02X}), got command id 0x{cmd_id:02X} "
            f"(arbitration id 0x{msg.arbitration_id:03X})"
        )
    if node_id is not None and node != node_id:
        raise ValueError(f"expected node {node_id}, got node {node}")
    if msg.is_remote_frame:
        raise ValueError(f"expected a {cmd.name} data frame, got a remote (RTR) frame")
    want = DLC[cmd]
    if msg.dlc != want or len(msg.data) != want:
        raise ValueError(
            f"expected DLC {want} for {cmd.name}, got DLC {msg.dlc} with {len(msg.data)} bytes"
        )
    return node


# ----------------------------------------------------------------------------- host → drive


def encode_estop(node_id: int) -> can.Message:
    """Estop (0x02): disarm the axis immediately and latch ESTOP_REQUESTED."""
    return _data(node_id, Command.ESTOP, b"")


def encode_set_axis_state(node_id: int, state: AxisState | int) -> can.Message:
    """Set_Axis_State (0x07): request axis state ``state`` (u32)."""
    if isinstance(state, bool):
        raise ValueError(f"state must be an AxisState, got {state!r}")
    value = AxisState(state)  # ValueError for a state the firmware does not define
    return _data(node_id, Command.SET_AXIS_STATE, struct.pack("<II", value, 0))


def encode_set_controller_mode(
    node_id: int, control_mode: ControlMode | int, input_mode: InputMode | int
) -> can.Message:
    """Set_Controller_Mode (0x0B): Control_Mode u32, Input_Mode u32."""
    cm = ControlMode(control_mode)
    im = InputMode(input_mode)
    return _data(node_id, Command.SET_CONTROLLER_MODE, struct.pack("<II", cm, im))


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
        never wrapped or clamped).
    """
    # The per-cycle path: one validation of plain floats, a precompiled struct.  Any
    # value it does not accept takes the checked path below, which says what is wrong.
    try:
        pos = float(position_rev)
        vel = round(float(velocity_ff_rev_s) / FF_SCALE)
        trq = round(float(torque_ff_Nm) / FF_SCALE)
    except (OverflowError, ValueError):  # ±inf, NaN
        pass
    else:
        if (abs(pos) <= FLOAT32_MAX and _INT16_MIN <= vel <= _INT16_MAX
                and _INT16_MIN <= trq <= _INT16_MAX and type(node_id) is int
                and 0 <= node_id <= NODE_ID_MAX):
            return can.Message(arbitration_id=(node_id << CMD_ID_BITS) | _SET_INPUT_POS_ID,
                               is_extended_id=False, dlc=8,
                               data=_SET_INPUT_POS.pack(pos, vel, trq))
    pos = _float32("position_rev", position_rev)
    vel = _fixed_int16("velocity_ff_rev_s", velocity_ff_rev_s, "rev/s")
    trq = _fixed_int16("torque_ff_Nm", torque_ff_Nm, "N·m")
    return _data(node_id, Command.SET_INPUT_POS, _SET_INPUT_POS.pack(pos, vel, trq))


_SET_INPUT_POS = struct.Struct("<fhh")
_SET_INPUT_POS_ID = int(Command.SET_INPUT_POS)

pack_set_input_pos = _SET_INPUT_POS.pack
"""Set_Input_Pos's 8 data bytes from ``(position_rev float32, vel_ff int16, torque_ff
int16)``, the raw fields already in range (what :func:`encode_set_input_pos` packs)."""


_new_message = can.Message.__new__


def data_frame(arbitration_id: int, data: bytes) -> can.Message:
    """``can.Message(arbitration_id=..., is_extended_id=False, dlc=len(data), data=data)``.

    Filled in slot by slot (the constructor's keyword handling costs as much as the
    rest of a setpoint's encode); every slot gets the constructor's value.

    Parameters
    ----------
    arbitration_id : int
        Standard 11-bit id (not checked: the caller built it).
    data : bytes
        Payload, at most 8 bytes.
    """
    m = _new_message(can.Message)
    m.timestamp = 0.0
    m.arbitration_id = arbitration_id
    m.is_extended_id = False
    m.is_remote_frame = False
    m.is_error_frame = False
    m.channel = None
    m.is_fd = False
    m.is_rx = True
    m.bitrate_switch = False
    m.error_state_indicator = False
    m.data = bytearray(data)
    m.dlc = len(data)
    return m


def set_input_pos_id(node_id: int) -> int:
    """The arbitration id of Set_Input_Pos to node ``node_id`` (0..63)."""
    return arbitration_id(node_id, Command.SET_INPUT_POS)


def encode_set_limits(
    node_id: int, velocity_limit_rev_s: float, current_limit_A: float
) -> can.Message:
    """Set_Limits (0x0F): Velocity_Limit [rev/s] and Current_Limit [A], float32, both ≥ 0."""
    vel = _float32("velocity_limit_rev_s", velocity_limit_rev_s)
    cur = _float32("current_limit_A", current_limit_A)
    if vel < 0.0 or cur < 0.0:
        raise ValueError(f"limits must be >= 0, got velocity {vel} rev/s, current {cur} A")
    return _data(node_id, Command.SET_LIMITS, struct.pack("<ff", vel, cur))


def encode_clear_errors(node_id: int, identify: bool = False) -> can.Message:
    """Clear_Errors (0x18): clear the error state; ``identify`` blinks the LED."""
    return _data(node_id, Command.CLEAR_ERRORS, bytes([1 if identify else 0]))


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


def request_heartbeat(node_id: int) -> can.Message:
    """RTR request for Heartbeat."""
    return encode_request(node_id, Command.HEARTBEAT)


def request_error(node_id: int) -> can.Message:
    """RTR request for Get_Error."""
    return encode_request(node_id, Command.GET_ERROR)


def request_encoder_estimates(node_id: int) -> can.Message:
    """RTR request for Get_Encoder_Estimates."""
    return encode_request(node_id, Command.GET_ENCODER_ESTIMATES)


def request_iq(node_id: int) -> can.Message:
    """RTR request for Get_Iq."""
    return encode_request(node_id, Command.GET_IQ)


def request_torques(node_id: int) -> can.Message:
    """RTR request for Get_Torques."""
    return encode_request(node_id, Command.GET_TORQUES)


# ----------------------------------------------------------------------------- drive → host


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


def _enum_or_int(enum: type[IntEnum], value: int) -> IntEnum | int:
    try:
        return enum(value)
    except ValueError:
        return value


def encode_heartbeat(
    node_id: int,
    axis_error: AxisError | int,
    axis_state: AxisState | int,
    procedure_result: ProcedureResult | int = ProcedureResult.SUCCESS,
    trajectory_done: bool = False,
) -> can.Message:
    """Heartbeat (0x01) as a drive sends it (used by simulated drives and tests)."""
    err = _uint32("axis_error", int(axis_error))
    state, result = int(axis_state), int(procedure_result)
    if not (0 <= state <= 0xFF and 0 <= result <= 0xFF):
        raise ValueError(f"axis_state and procedure_result must be u8, got {state}, {result}")
    payload = struct.pack("<IBBBB", err, state, result, 1 if trajectory_done else 0, 0)
    return _data(node_id, Command.HEARTBEAT, payload)


def decode_heartbeat(msg: can.Message) -> Heartbeat:
    """Decode a Heartbeat (0x01) frame."""
    node = _check(msg, Command.HEARTBEAT)
    err, state, result, flags, _reserved = _HEARTBEAT.unpack(msg.data)
    return Heartbeat(
        node_id=node,
        axis_error=AxisError.NONE if err == 0 else AxisError(err),  # the usual case, fast
        axis_state=_AXIS_STATES.get(state, state),  # _enum_or_int, by table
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
        "<II", _uint32("active_errors", int(active_errors)),
        _uint32("disarm_reason", int(disarm_reason)),
    )
    return _data(node_id, Command.GET_ERROR, payload)


def decode_error_status(msg: can.Message) -> ErrorStatus:
    """Decode a Get_Error (0x03) answer."""
    node = _check(msg, Command.GET_ERROR)
    active, disarm = struct.unpack("<II", bytes(msg.data))
    return ErrorStatus(node, AxisError(active), AxisError(disarm))


def _two_floats(
    node_id: int, cmd: Command, a: tuple[str, float], b: tuple[str, float]
) -> can.Message:
    return _data(node_id, cmd, struct.pack("<ff", _float32(*a), _float32(*b)))


def encode_encoder_estimates(
    node_id: int, position_rev: float, velocity_rev_s: float
) -> can.Message:
    """Get_Encoder_Estimates (0x09) answer as a drive sends it."""
    return _two_floats(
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
    node = _check(msg, Command.GET_ENCODER_ESTIMATES)
    pos, vel = _TWO_FLOAT32.unpack(msg.data)
    return node, pos, vel


def encode_iq(node_id: int, iq_setpoint_A: float, iq_measured_A: float) -> can.Message:
    """Get_Iq (0x14) answer as a drive sends it."""
    return _two_floats(
        node_id, Command.GET_IQ, ("iq_setpoint_A", iq_setpoint_A), ("iq_measured_A", iq_measured_A)
    )


def decode_iq(msg: can.Message) -> Iq:
    """Decode a Get_Iq (0x14) frame."""
    return Iq(*unpack_iq(msg))


def unpack_iq(msg: can.Message) -> tuple[int, float, float]:
    """:func:`decode_iq` as a tuple: node id, Iq setpoint [A], Iq measured [A]."""
    node = _check(msg, Command.GET_IQ)
    sp, meas = _TWO_FLOAT32.unpack(msg.data)
    return node, sp, meas


def encode_torques(node_id: int, torque_target_Nm: float, torque_estimate_Nm: float) -> can.Message:
    """Get_Torques (0x1C) answer as a drive sends it."""
    return _two_floats(
        node_id, Command.GET_TORQUES,
        ("torque_target_Nm", torque_target_Nm), ("torque_estimate_Nm", torque_estimate_Nm),
    )


def decode_torques(msg: can.Message) -> Torques:
    """Decode a Get_Torques (0x1C) frame."""
    node = _check(msg, Command.GET_TORQUES)
    target, estimate = struct.unpack("<ff", bytes(msg.data))
    return Torques(node, target, estimate)


# ------------------------------------------------------------------ host → drive, decoded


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
    node = _check(msg, Command.SET_INPUT_POS)
    pos, vel, trq = struct.unpack("<fhh", bytes(msg.data))
    return InputPos(node, pos, vel * FF_SCALE, trq * FF_SCALE)


def decode_set_controller_mode(msg: can.Message) -> ControllerModes:
    """Decode a Set_Controller_Mode (0x0B) frame."""
    node = _check(msg, Command.SET_CONTROLLER_MODE)
    cm, im = struct.unpack("<II", bytes(msg.data))
    return ControllerModes(node, _enum_or_int(ControlMode, cm), _enum_or_int(InputMode, im))


def decode_set_limits(msg: can.Message) -> Limits:
    """Decode a Set_Limits (0x0F) frame."""
    node = _check(msg, Command.SET_LIMITS)
    vel, cur = struct.unpack("<ff", bytes(msg.data))
    return Limits(node, vel, cur)


def decode_set_axis_state(msg: can.Message) -> AxisStateRequest:
    """Decode a Set_Axis_State (0x07) frame."""
    node = _check(msg, Command.SET_AXIS_STATE)
    state, _pad = struct.unpack("<II", bytes(msg.data))
    return AxisStateRequest(node, _enum_or_int(AxisState, state))


def decode_clear_errors(msg: can.Message) -> ClearErrors:
    """Decode a Clear_Errors (0x18) frame."""
    node = _check(msg, Command.CLEAR_ERRORS)
    return ClearErrors(node, bool(msg.data[0]))


def decode_estop(msg: can.Message) -> Estop:
    """Decode an Estop (0x02) frame."""
    return Estop(_check(msg, Command.ESTOP))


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


def request_version(node_id: int) -> can.Message:
    """RTR request for Get_Version."""
    return encode_request(node_id, Command.GET_VERSION)


def request_temperature(node_id: int) -> can.Message:
    """RTR request for Get_Temperature."""
    return encode_request(node_id, Command.GET_TEMPERATURE)


def request_bus_voltage_current(node_id: int) -> can.Message:
    """RTR request for Get_Bus_Voltage_Current."""
    return encode_request(node_id, Command.GET_BUS_VOLTAGE_CURRENT)


def request_powers(node_id: int) -> can.Message:
    """RTR request for Get_Powers."""
    return encode_request(node_id, Command.GET_POWERS)


def request_address(node_id: int = BROADCAST_NODE_ID) -> can.Message:
    """RTR request for Address; on node 0x3F (the default) every drive answers."""
    return encode_request(node_id, Command.ADDRESS)


# ------------------------------------------------------------- more host → drive commands


def _one_float(node_id: int, cmd: Command, name: str, value: float) -> can.Message:
    return _data(node_id, cmd, struct.pack("<fI", _float32(name, value), 0))


def encode_set_input_vel(node_id: int, velocity_rev_s: float,
                         torque_ff_Nm: float = 0.0) -> can.Message:
    """Set_Input_Vel (0x0D): Input_Vel [rev/s] and Input_Torque_FF [N·m], float32.

    In position control both act as feed-forwards of the cascade (the firmware's
    ``input_vel`` and ``input_torque``).
    """
    return _two_floats(node_id, Command.SET_INPUT_VEL, ("velocity_rev_s", velocity_rev_s),
                       ("torque_ff_Nm", torque_ff_Nm))


def encode_set_input_torque(node_id: int, torque_Nm: float) -> can.Message:
    """Set_Input_Torque (0x0E): Input_Torque [N·m], float32 (a feed-forward in position
    and velocity control)."""
    return _one_float(node_id, Command.SET_INPUT_TORQUE, "torque_Nm", torque_Nm)


def encode_set_traj_vel_limit(node_id: int, velocity_rev_s: float) -> can.Message:
    """Set_Traj_Vel_Limit (0x11): TRAP_TRAJ cruise velocity [rev/s], float32."""
    return _one_float(node_id, Command.SET_TRAJ_VEL_LIMIT, "velocity_rev_s", velocity_rev_s)


def encode_set_traj_accel_limits(node_id: int, accel_rev_s2: float,
                                 decel_rev_s2: float) -> can.Message:
    """Set_Traj_Accel_Limits (0x12): TRAP_TRAJ acceleration and deceleration [rev/s²]."""
    return _two_floats(node_id, Command.SET_TRAJ_ACCEL_LIMITS, ("accel_rev_s2", accel_rev_s2),
                       ("decel_rev_s2", decel_rev_s2))


def encode_set_traj_inertia(node_id: int, inertia_Nm_per_rev_s2: float) -> can.Message:
    """Set_Traj_Inertia (0x13): TRAP_TRAJ torque feed-forward per acceleration
    [N·m/(rev/s²)]."""
    return _one_float(node_id, Command.SET_TRAJ_INERTIA, "inertia_Nm_per_rev_s2",
                      inertia_Nm_per_rev_s2)


def encode_set_absolute_position(node_id: int, position_rev: float) -> can.Message:
    """Set_Absolute_Position (0x19): make the position estimate read ``position_rev``."""
    return _one_float(node_id, Command.SET_ABSOLUTE_POSITION, "position_rev", position_rev)


def encode_set_pos_gain(node_id: int, pos_gain: float) -> can.Message:
    """Set_Pos_Gain (0x1A): ``pos_gain`` [(rev/s)/rev], float32."""
    return _one_float(node_id, Command.SET_POS_GAIN, "pos_gain", pos_gain)


def encode_set_vel_gains(node_id: int, vel_gain: float,
                         vel_integrator_gain: float) -> can.Message:
    """Set_Vel_Gains (0x1B): ``vel_gain`` [N·m/(rev/s)], ``vel_integrator_gain`` [N·m/rev]."""
    return _two_floats(node_id, Command.SET_VEL_GAINS, ("vel_gain", vel_gain),
                       ("vel_integrator_gain", vel_integrator_gain))


def encode_reboot(node_id: int, action: RebootAction | int = RebootAction.REBOOT) -> can.Message:
    """Reboot (0x16): Action u8 (reboot, save / erase configuration, enter DFU)."""
    return _data(node_id, Command.REBOOT, bytes([RebootAction(action)]))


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
    return _data(node_id, Command.ADDRESS, payload)


SDO_TYPES: dict[str, str] = {
    "bool": "<?", "uint8": "<B", "int8": "<b", "uint16": "<H", "int16": "<h",
    "uint32": "<I", "int32": "<i", "float": "<f",
}
"""``struct`` format of each endpoint type an SDO value can carry (≤ 4 bytes)."""


def pack_sdo_value(value: bool | int | float, type_name: str) -> bytes:
    """The 4 value bytes of an SDO frame for a value of ``flat_endpoints.json`` type
    ``type_name`` (zero-padded).

    Raises
    ------
    ValueError
        An unknown type (the message lists the known ones) or a value that does not
        fit it.
    """
    fmt = _sdo_format(type_name)
    if type_name == "float":
        value = _float32("value", float(value))
    try:
        raw = struct.pack(fmt, value)
    except struct.error as exc:
        raise ValueError(f"value {value!r} does not fit SDO type {type_name}: {exc}") from None
    return (raw + bytes(4))[:4]


def unpack_sdo_value(data: bytes, type_name: str) -> bool | int | float:
    """Read a value of ``type_name`` from the 4 value bytes of an SDO frame."""
    return struct.unpack_from(_sdo_format(type_name), bytes(data))[0]


def _sdo_format(type_name: str) -> str:
    fmt = SDO_TYPES.get(type_name)
    if fmt is None:
        raise ValueError(f"SDO type {type_name!r} is not carried in 4 bytes; "
                         f"known: {sorted(SDO_TYPES)}")
    return fmt


def _sdo(node_id: int, cmd: Command, first: int, endpoint_id: int, third: int,
         value: bytes) -> can.Message:
    if isinstance(endpoint_id, bool) or not isinstance(endpoint_id, int) \
            or not 0 <= endpoint_id <= 0xFFFF:
        raise ValueError(f"endpoint_id must be a uint16, got {endpoint_id!r}")
    if len(value) != 4:
        raise ValueError(f"an SDO value is 4 bytes, got {len(value)}")
    return _data(node_id, cmd, struct.pack("<BHB", first, endpoint_id, third) + bytes(value))


def encode_rx_sdo(node_id: int, opcode: SdoOpcode | int, endpoint_id: int,
                  value: bytes = bytes(4)) -> can.Message:
    """RxSdo (0x04): read (``value`` ignored) or write endpoint ``endpoint_id``.

    ``value`` is 4 bytes from :func:`pack_sdo_value`.
    """
    return _sdo(node_id, Command.RX_SDO, SdoOpcode(opcode), endpoint_id, 0, value)


def encode_tx_sdo(node_id: int, endpoint_id: int, value: bytes,
                  status: SdoStatus | int = SdoStatus.OK) -> can.Message:
    """TxSdo (0x05): a drive's answer to an SDO read (``status`` in Reserved0)."""
    return _sdo(node_id, Command.TX_SDO, SdoStatus(status), endpoint_id, 0, value)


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


@dataclass(frozen=True)
class Sdo:
    """RxSdo (0x04) or TxSdo (0x05).  ``opcode`` is None for TxSdo, ``status`` for RxSdo
    is always OK; ``value`` holds the 4 raw value bytes."""

    node_id: int
    opcode: SdoOpcode | int | None
    endpoint_id: int
    value: bytes
    status: SdoStatus | int = SdoStatus.OK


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


def encode_version(node_id: int, hw_version: tuple[int, int, int],
                   fw_version: tuple[int, int, int], fw_unreleased: int = 0,
                   protocol_version: int = 2) -> can.Message:
    """Get_Version (0x00) answer as a drive sends it (protocol version 2 in 0.6)."""
    fields = (protocol_version, *hw_version, *fw_version, fw_unreleased)
    if len(fields) != 8 or not all(isinstance(x, int) and 0 <= x <= 0xFF for x in fields):
        raise ValueError(f"version fields must be 8 u8 values, got {fields}")
    return _data(node_id, Command.GET_VERSION, bytes(fields))


def decode_version(msg: can.Message) -> Version:
    """Decode a Get_Version (0x00) frame."""
    node = _check(msg, Command.GET_VERSION)
    b = bytes(msg.data)
    return Version(node, b[0], (b[1], b[2], b[3]), (b[4], b[5], b[6]), b[7])


def encode_temperature(node_id: int, fet_temperature_C: float,
                       motor_temperature_C: float) -> can.Message:
    """Get_Temperature (0x15) answer as a drive sends it."""
    return _two_floats(node_id, Command.GET_TEMPERATURE,
                       ("fet_temperature_C", fet_temperature_C),
                       ("motor_temperature_C", motor_temperature_C))


def decode_temperature(msg: can.Message) -> Temperature:
    """Decode a Get_Temperature (0x15) frame."""
    node = _check(msg, Command.GET_TEMPERATURE)
    return Temperature(node, *struct.unpack("<ff", bytes(msg.data)))


def encode_bus_voltage_current(node_id: int, bus_voltage_V: float,
                               bus_current_A: float) -> can.Message:
    """Get_Bus_Voltage_Current (0x17) answer as a drive sends it."""
    return _two_floats(node_id, Command.GET_BUS_VOLTAGE_CURRENT,
                       ("bus_voltage_V", bus_voltage_V), ("bus_current_A", bus_current_A))


def decode_bus_voltage_current(msg: can.Message) -> BusVoltageCurrent:
    """Decode a Get_Bus_Voltage_Current (0x17) frame."""
    node = _check(msg, Command.GET_BUS_VOLTAGE_CURRENT)
    return BusVoltageCurrent(node, *struct.unpack("<ff", bytes(msg.data)))


def encode_powers(node_id: int, electrical_power_W: float,
                  mechanical_power_W: float) -> can.Message:
    """Get_Powers (0x1D) answer as a drive sends it."""
    return _two_floats(node_id, Command.GET_POWERS, ("electrical_power_W", electrical_power_W),
                       ("mechanical_power_W", mechanical_power_W))


def decode_powers(msg: can.Message) -> Powers:
    """Decode a Get_Powers (0x1D) frame."""
    node = _check(msg, Command.GET_POWERS)
    return Powers(node, *struct.unpack("<ff", bytes(msg.data)))


def decode_address(msg: can.Message) -> Address:
    """Decode an Address (0x06) data frame (the node id is the payload's)."""
    _check(msg, Command.ADDRESS)
    b = bytes(msg.data)
    return Address(b[0], int.from_bytes(b[1:7], "little"))


def decode_rx_sdo(msg: can.Message) -> Sdo:
    """Decode an RxSdo (0x04) frame; an unknown opcode stays an int."""
    node = _check(msg, Command.RX_SDO)
    opcode, endpoint, _reserved = struct.unpack_from("<BHB", bytes(msg.data))
    return Sdo(node, _enum_or_int(SdoOpcode, opcode), endpoint, bytes(msg.data)[4:8])


def decode_tx_sdo(msg: can.Message) -> Sdo:
    """Decode a TxSdo (0x05) frame."""
    node = _check(msg, Command.TX_SDO)
    status, endpoint, _reserved = struct.unpack_from("<BHB", bytes(msg.data))
    return Sdo(node, None, endpoint, bytes(msg.data)[4:8], _enum_or_int(SdoStatus, status))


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
    node = _check(msg, cmd)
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
    node = _check(msg, Command.REBOOT)
    return Reboot(node, _enum_or_int(RebootAction, msg.data[0]))
