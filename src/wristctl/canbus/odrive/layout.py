"""CANSimple's frame layout: ids, command numbers, payload lengths, field checks.

Standard 11-bit arbitration id ``node_id << 5 | cmd_id``, payload little-endian,
floats IEEE-754 binary32.  A ``Get_*`` value is requested with a remote (RTR) frame
of the same id; the request's DLC equals the length of the answer so that a request
and an answer sent at the same moment arbitrate identically (ISO 11898-1 recommends
matching DLCs for RTR frames).

The field checks here (:func:`float32`, :func:`fixed_int16`, ...) raise
:class:`ValueError` naming the field and the allowed range; :func:`command_frame`
builds a data frame after checking the node id and :func:`checked_node` validates a
received one.  The message codecs (:mod:`.commands`, :mod:`.feedback`, :mod:`.sdo`)
are built from them.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import IntEnum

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


INT16_MIN, INT16_MAX = -(1 << 15), (1 << 15) - 1


UINT32_MAX = (1 << 32) - 1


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
    if type(node_id) is int and 0 <= node_id <= NODE_ID_MAX:  # every frame's case
        return (node_id << CMD_ID_BITS) | cmd  # int | IntEnum is an int, without int()
    return NodeAddress(node_id).arbitration_id(cmd)


def split_arbitration_id(arbitration_id: int) -> tuple[int, int]:
    """Split a standard id into ``(node_id, cmd_id)``; ``cmd_id`` may be unknown."""
    if not 0 <= arbitration_id <= STANDARD_ID_MAX:
        raise ValueError(f"expected an 11-bit arbitration id, got 0x{arbitration_id:X}")
    return arbitration_id >> CMD_ID_BITS, arbitration_id & CMD_ID_MASK


def finite(name: str, value: float) -> float:
    """``value`` as a float; ValueError naming field ``name`` when it is not finite."""
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be finite, got {x}")
    return x


def float32(name: str, value: float) -> float:
    """``value`` for a float32 field ``name``: finite and within ±FLOAT32_MAX, else
    ValueError."""
    x = finite(name, value)
    # struct would raise OverflowError; say what is allowed instead.
    if abs(x) > FLOAT32_MAX:
        raise ValueError(f"{name} = {x} does not fit an IEEE-754 float32")
    return x


def uint32(name: str, value: int) -> int:
    """``value`` for a u32 field ``name``: an int (not a bool) in [0, 2³² − 1], else
    ValueError."""
    if isinstance(value, bool) or not isinstance(value, int):
        raise ValueError(f"{name} must be an int, got {value!r}")
    if not 0 <= value <= UINT32_MAX:
        raise ValueError(f"{name} must be a uint32, got {value}")
    return int(value)


def fixed_int16(name: str, value: float, unit: str) -> int:
    """The raw int16 of a ``FF_SCALE`` fixed-point field ``name`` (``value`` in
    ``unit``, rounded to nearest); ValueError with the allowed range on overflow, never
    wrapped."""
    x = finite(name, value)
    scaled = x / FF_SCALE  # ±inf for the largest finite values: an overflow too
    raw = round(scaled) if math.isfinite(scaled) else scaled
    if not INT16_MIN <= raw <= INT16_MAX:
        lo, hi = INT16_MIN * FF_SCALE, INT16_MAX * FF_SCALE
        raise ValueError(
            f"{name} = {x} {unit} overflows the int16 x {FF_SCALE} field; "
            f"allowed [{lo:.3f}, {hi:.3f}] {unit}"
        )
    return raw


def command_frame(node_id: int, cmd: Command, payload: bytes) -> can.Message:
    """A standard data frame of ``cmd`` to node ``node_id`` (checked, 0..63)."""
    return can.Message(
        arbitration_id=arbitration_id(node_id, cmd),
        is_extended_id=False,
        dlc=len(payload),
        data=payload,
    )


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


def checked_node(msg: can.Message, cmd: Command, *, node_id: int | None = None) -> int:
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


def float_pair_frame(
    node_id: int, cmd: Command, a: tuple[str, float], b: tuple[str, float]
) -> can.Message:
    """A frame of two float32 fields, each given as ``(name, value)`` in the command's
    units."""
    return command_frame(node_id, cmd, struct.pack("<ff", float32(*a), float32(*b)))


def float_frame(node_id: int, cmd: Command, name: str, value: float) -> can.Message:
    """A frame of one float32 field (then 4 zero bytes), in the command's units."""
    return command_frame(node_id, cmd, struct.pack("<fI", float32(name, value), 0))


def enum_or_int(enum: type[IntEnum], value: int) -> IntEnum | int:
    """``enum(value)``, or ``value`` itself when the enum does not name it (a newer
    firmware's number stays readable)."""
    try:
        return enum(value)
    except ValueError:
        return value
